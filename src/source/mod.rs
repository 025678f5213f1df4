//! Capture sources (placeholder while the camera module lands).
