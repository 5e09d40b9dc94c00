//! PSNR (RGB, 8-bit, peak 255) of two PNGs of equal size:
//! `cargo run --release -p pbvr-core --example psnr -- A.png B.png`.

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 3 {
        eprintln!("usage: psnr A.png B.png");
        std::process::exit(2);
    }
    let load = |p: &str| match image::open(p) {
        Ok(i) => i.to_rgb8(),
        Err(e) => {
            eprintln!("psnr: {p}: {e}");
            std::process::exit(1);
        }
    };
    let (a, b) = (load(&args[1]), load(&args[2]));
    if a.dimensions() != b.dimensions() {
        eprintln!("psnr: sizes differ: {:?} vs {:?}", a.dimensions(), b.dimensions());
        std::process::exit(1);
    }
    let se: f64 = a.as_raw().iter().zip(b.as_raw()).map(|(&x, &y)| (x as f64 - y as f64).powi(2)).sum();
    let mse = se / a.as_raw().len() as f64;
    let psnr = if mse > 0.0 { 10.0 * (255.0f64 * 255.0 / mse).log10() } else { f64::INFINITY };
    println!("{psnr:.2}");
}
