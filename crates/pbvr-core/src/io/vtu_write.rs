//! Binary VTU writer (being written).
