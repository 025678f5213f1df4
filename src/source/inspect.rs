//! Capture summary (placeholder).
