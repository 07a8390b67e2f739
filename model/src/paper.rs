//! Placeholder for the Section IV-A reproduction (filled in below).
