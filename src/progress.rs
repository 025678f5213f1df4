//! Progress line of long runs: share of the input read, frames/s and the time left.

/// Progress at one moment of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Share of the input consumed, in `[0, 1]`, when the source can tell.
    pub share: Option<f64>,
    /// Seconds since the start.
    pub elapsed_s: f64,
}

impl Progress {
    /// Progress from a share (NaN or out of range = unknown) and the elapsed time.
    pub fn new(share: f64, elapsed_s: f64) -> Self {
        Progress {
            share: (share.is_finite() && (0.0..=1.0).contains(&share)).then_some(share),
            elapsed_s,
        }
    }

    /// Seconds left, extrapolating the average rate so far; `None` until 1 % is done.
    pub fn eta_s(&self) -> Option<f64> {
        let s = self.share.filter(|s| *s >= 0.01)?;
        Some(self.elapsed_s * (1.0 - s) / s)
    }

    /// `"42%"`, or `"?"` when unknown.
    pub fn percent(&self) -> String {
        self.share
            .map_or_else(|| "?".into(), |s| format!("{:.0}%", s * 100.0))
    }

    /// `"1:05"` (or `"1:02:03"`), or `"?"` when unknown.
    pub fn eta(&self) -> String {
        self.eta_s().map_or_else(|| "?".into(), clock)
    }

    /// The terminal line: bar, share, frame count, rate and ETA (fixed width, no newline).
    pub fn bar(&self, frames: u64, fps: f64) -> String {
        const WIDTH: usize = 24;
        let filled = self
            .share
            .map_or(0, |s| ((s * WIDTH as f64).round() as usize).min(WIDTH));
        format!(
            "  [{}{}] {:>4}  frame {frames}  {fps:.1} frames/s  ETA {}   ",
            "#".repeat(filled),
            ".".repeat(WIDTH - filled),
            self.percent(),
            self.eta()
        )
    }
}

impl Progress {
    /// The terminal line of a live run: frames so far, the recent rate and the latency from
    /// a frame's arrival to the end of its pose inference (fixed width, no newline).
    pub fn live_line(frames: u64, fps: f64, latency_ms: f64) -> String {
        format!("  live  frame {frames}  {fps:.1} frames/s  latency {latency_ms:.0} ms   ")
    }
}

fn clock(seconds: f64) -> String {
    let s = seconds.round() as u64;
    if s >= 3600 {
        format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
    } else {
        format!("{}:{:02}", s / 60, s % 60)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eta_extrapolates_the_average_rate() {
        // A quarter read in 10 s: 30 s to go.
        let p = Progress::new(0.25, 10.0);
        assert_eq!(p.eta_s(), Some(30.0));
        assert_eq!(p.eta(), "0:30");
        assert_eq!(p.percent(), "25%");
        assert!(p.bar(7, 2.5).contains("[######..................]"));
        assert_eq!(Progress::new(0.5, 3725.0).eta(), "1:02:05");
    }

    #[test]
    fn the_live_line_shows_rate_and_latency() {
        let line = Progress::live_line(42, 29.96, 187.4);
        assert_eq!(line.trim(), "live  frame 42  30.0 frames/s  latency 187 ms");
    }

    #[test]
    fn unknown_share_says_so() {
        for share in [f64::NAN, -0.1, 1.5] {
            let p = Progress::new(share, 5.0);
            assert_eq!((p.eta(), p.percent()), ("?".to_string(), "?".to_string()));
        }
        assert_eq!(Progress::new(0.001, 5.0).eta_s(), None);
        assert_eq!(Progress::new(1.0, 5.0).eta_s(), Some(0.0));
    }
}
