//! Subdivision (placeholder).
