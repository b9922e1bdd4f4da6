//! The counted heap of the application: every allocation goes through a
//! counting global allocator, so that `sediment bench` can report the peak
//! heap of one piece of work. It lives in the binary, never in the library,
//! so that crates depending on `sediment` keep their own allocator.

/// Every heap allocation is counted (one relaxed atomic add per call), so
/// that [`HeapProbe`] can give the peak heap use of one step of work.
#[global_allocator]
static HEAP: peak_alloc::PeakAlloc = peak_alloc::PeakAlloc;

/// The peak heap use of the work done since [`HeapProbe::start`], above
/// what was allocated at the start.
pub struct HeapProbe {
    start: usize,
}

impl HeapProbe {
    pub fn start() -> Self {
        HEAP.reset_peak_usage();
        Self {
            start: HEAP.current_usage(),
        }
    }

    pub fn peak_mib(&self) -> f64 {
        HEAP.peak_usage().saturating_sub(self.start) as f64 / (1u64 << 20) as f64
    }
}
