//! Marker sets (placeholder).
