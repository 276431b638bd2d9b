//! Topology (placeholder).
