//! The viewer's memory as the process sees it: the resident memory and the C heap for the
//! soak's frame log, and the allocator's parameters a long session runs with
//! ([`settle_allocator`]; docs/reliability.md, "The viewer").

/// This process's resident memory in bytes (Linux: `/proc/self/statm`), for the frame log.
pub fn resident_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = s.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}

/// The C heap of this process in bytes, `(in use, held)` (glibc's `mallinfo2`: the bytes of
/// live allocations, and what the allocator holds from the system, arenas and mmapped blocks
/// together), for the soak's frame log: a resident memory that grows while the heap in use
/// stays flat is the allocator's fragmentation, not a leak. None off glibc.
pub fn heap_bytes() -> Option<(u64, u64)> {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallinfo2 takes no arguments and returns a plain struct by value.
        let m = unsafe { libc::mallinfo2() };
        let in_use = (m.uordblks + m.hblkhd) as u64;
        let held = (m.arena + m.hblkhd) as u64;
        Some((in_use, held))
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        None
    }
}

/// Fixes glibc's allocator parameters for a long session, before the window's threads start:
/// large blocks (meshes, pictures, subpixel buffers, texture uploads; from 1 MiB) are always
/// mapped and unmapped on their own, and free memory at the heap's top is given back from
/// 8 MiB. glibc's default raises its mmap threshold each time a mapped block is freed, so the
/// next blocks of that size come from the heap and leave holes there when a resize or a volume
/// switch frees them: measured over 10,000 soak frames the heap in use stayed at 89–92 MiB
/// while the heap held from the system grew by a quarter. Returns whether glibc took the
/// settings (false off glibc).
pub fn settle_allocator() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only sets glibc's allocator parameters.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 20) == 1 && libc::mallopt(libc::M_TRIM_THRESHOLD, 8 << 20) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resident_memory_is_read() {
        assert!(resident_bytes().is_some_and(|b| b > 1 << 20));
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        {
            // 256 MiB (zeroed: mapped, not touched), so that what other tests allocate meanwhile
            // (well under 64 MiB) cannot hide it.
            let before = heap_bytes().expect("glibc's heap figures");
            let block = std::hint::black_box(vec![0u8; 256 << 20]);
            let during = heap_bytes().unwrap();
            assert!(during.0 >= before.0 + (192 << 20), "{before:?} -> {during:?}");
            assert!(during.1 + (64 << 20) >= during.0, "held {during:?}");
            drop(block);
            assert!(heap_bytes().unwrap().0 + (192 << 20) < during.0);
            assert!(settle_allocator(), "glibc refused the viewer's allocator settings");
        }
    }
}
