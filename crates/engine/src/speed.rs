//! Measuring the machine for the speed report: the core clock and the FMA throughput that an
//! ideal kernel reaches, so engine speeds can be stated as a share of the FMA peak.
//!
//! The peak of a CPU is `cores x FMA units per core x lanes x clock`. The clock is measured by
//! timing a chain of dependent integer additions (one per cycle on every x86-64 core of the
//! last decade); the FMA units by timing 24 independent chains of 512-bit FMAs (enough to
//! cover the latency), per thread and on all threads at once.
//!
//! The timing method of the speed report is here too: [`timed`] (wall and CPU time),
//! [`median`], the heap accounting of [`CountingAlloc`] and the machine's [`MachinePeak`].

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Measured clock (GHz) from a dependent integer-add chain of ~`adds` additions.
pub fn clock_ghz(adds: u64) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        let n = (adds / 4).max(1) * 4;
        let t = Instant::now();
        let mut x: u64 = 0;
        // SAFETY: pure register arithmetic.
        unsafe {
            std::arch::asm!(
                "2:",
                "add {x}, {one}",
                "add {x}, {one}",
                "add {x}, {one}",
                "add {x}, {one}",
                "sub {n}, 4",
                "jnz 2b",
                x = inout(reg) x,
                n = inout(reg) n => _,
                one = in(reg) 1u64,
                options(nomem, nostack),
            );
        }
        std::hint::black_box(x);
        n as f64 / t.elapsed().as_secs_f64() / 1e9
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = adds;
        f64::NAN
    }
}

/// Multiply-adds per second (lanes counted, `f32`) one thread reaches with 512-bit FMAs over
/// `iterations` rounds of 24 independent FMAs; NaN without AVX-512F.
pub fn fma_rate_one_thread(iterations: usize) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        let t = Instant::now();
        // SAFETY: the feature was detected.
        let r = unsafe { fma_chains(iterations) };
        std::hint::black_box(r);
        return (iterations * 24 * 16) as f64 / t.elapsed().as_secs_f64();
    }
    let _ = iterations;
    f64::NAN
}

/// `threads` threads running the FMA chains at once: (total multiply-adds per wall second,
/// sum over the threads of multiply-adds per second of each thread's own CPU time). When the
/// threads share one physical core (hyper-threads), the second figure is about one thread's
/// rate; on separate cores it is `threads` times it.
pub fn fma_rate_threads(threads: usize, iterations: usize) -> (f64, f64) {
    let t = Instant::now();
    let handles: Vec<_> = (0..threads.max(1))
        .map(|_| {
            std::thread::spawn(move || {
                let c0 = thread_cpu_seconds();
                std::hint::black_box(fma_rate_one_thread(iterations));
                match (c0, thread_cpu_seconds()) {
                    (Some(a), Some(b)) if b > a => (iterations * 24 * 16) as f64 / (b - a),
                    _ => f64::NAN,
                }
            })
        })
        .collect();
    let cpu_sum: f64 = handles.into_iter().map(|h| h.join().unwrap_or(f64::NAN)).sum();
    ((threads.max(1) * iterations * 24 * 16) as f64 / t.elapsed().as_secs_f64(), cpu_sum)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn fma_chains(iterations: usize) -> f32 {
    use std::arch::x86_64::*;
    let mut acc = [_mm512_set1_ps(0.0); 24];
    let a = _mm512_set1_ps(0.999_999);
    let b = _mm512_set1_ps(1e-7);
    for _ in 0..iterations {
        for r in acc.iter_mut() {
            *r = _mm512_fmadd_ps(*r, a, b);
        }
    }
    let mut s = _mm512_setzero_ps();
    for r in acc {
        s = _mm512_add_ps(s, r);
    }
    _mm512_reduce_add_ps(s)
}

/// The process's peak resident memory (VmHWM) in MiB, Linux only (`None` elsewhere).
pub fn peak_resident_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// The process's resident memory now (VmRSS) in MiB, Linux only.
pub fn resident_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Reset the peak resident memory to the current one (Linux `clear_refs` 5); false if refused.
pub fn reset_peak_resident() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// This thread's CPU time in seconds (`CLOCK_THREAD_CPUTIME_ID`, nanosecond resolution;
/// `None` where the clock is missing). Timing with it leaves out the time other processes held
/// the core (though not a hyper-thread sibling's share of it).
pub fn thread_cpu_seconds() -> Option<f64> {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: a valid pointer to a timespec.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        if rc == 0 {
            return Some(ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9);
        }
        None
    }
    #[cfg(not(unix))]
    None
}

/// This process's CPU time in seconds, all threads (`CLOCK_PROCESS_CPUTIME_ID`; `None` where
/// missing). Divided into work done, it gives a rate per core-second.
pub fn process_cpu_seconds() -> Option<f64> {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: a valid pointer to a timespec.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
        if rc == 0 {
            return Some(ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9);
        }
        None
    }
    #[cfg(not(unix))]
    None
}

/// The median of `values` (sorted in place; NaN for none): what the speed report states, as
/// other processes only ever slow a run down and the median ignores the worst runs.
pub fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        values[n / 2]
    } else {
        (values[n / 2 - 1] + values[n / 2]) / 2.0
    }
}

/// Run `f` and return its result with its wall-clock and CPU-time seconds (the process's CPU
/// time, all its threads; the wall time where the CPU clock is missing).
pub fn timed<T>(f: impl FnOnce() -> T) -> (T, f64, f64) {
    let cpu = process_cpu_seconds();
    let t = Instant::now();
    let r = f();
    let wall = t.elapsed().as_secs_f64();
    let cpu = match (cpu, process_cpu_seconds()) {
        (Some(a), Some(b)) => b - a,
        _ => wall,
    };
    (r, wall, cpu)
}

static HEAP_CURRENT: AtomicUsize = AtomicUsize::new(0);
static HEAP_PEAK: AtomicUsize = AtomicUsize::new(0);

/// A global allocator that defers to the system's and counts the bytes held now and at peak,
/// for [`heap_bytes`] and [`heap_peak_bytes`]. A binary installs it with
/// `#[global_allocator] static A: CountingAlloc = CountingAlloc;` (only a binary can).
pub struct CountingAlloc;

fn heap_grew(bytes: usize) {
    let now = HEAP_CURRENT.fetch_add(bytes, Ordering::Relaxed) + bytes;
    HEAP_PEAK.fetch_max(now, Ordering::Relaxed);
}

// SAFETY: every call defers to the system allocator with the same arguments; only counts.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's layout, passed on unchanged.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            heap_grew(layout.size());
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from this allocator, i.e. from `System`, with this layout.
        unsafe { System.dealloc(ptr, layout) };
        HEAP_CURRENT.fetch_sub(layout.size(), Ordering::Relaxed);
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: as for `dealloc`; `new_size` is the caller's.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            if new_size >= layout.size() {
                heap_grew(new_size - layout.size());
            } else {
                HEAP_CURRENT.fetch_sub(layout.size() - new_size, Ordering::Relaxed);
            }
        }
        p
    }
}

/// Bytes held through [`CountingAlloc`] now; 0 when it is not the global allocator.
pub fn heap_bytes() -> usize {
    HEAP_CURRENT.load(Ordering::Relaxed)
}

/// The most bytes held through [`CountingAlloc`] since the last [`reset_heap_peak`].
pub fn heap_peak_bytes() -> usize {
    HEAP_PEAK.load(Ordering::Relaxed)
}

/// Start a new peak from the bytes held now.
pub fn reset_heap_peak() {
    HEAP_PEAK.store(HEAP_CURRENT.load(Ordering::Relaxed), Ordering::Relaxed);
}

/// The machine's FMA peak: clock, FMA units and the cores that deliver them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MachinePeak {
    /// Hardware threads.
    pub threads: usize,
    /// Clock, GHz (dependent adds per CPU second, best of 3).
    pub clock_ghz: f64,
    /// 512-bit multiply-adds per CPU second of one thread (lanes counted, best of 9).
    pub fma_one_thread: f64,
    /// All threads at once: multiply-adds per wall second together.
    pub fma_all_threads_wall: f64,
    /// All threads at once: the sum of each thread's multiply-adds per its own CPU second.
    pub fma_all_threads_cpu: f64,
    /// FMA units per core (`fma_one_thread / 16 lanes / clock`, rounded).
    pub fma_units: f64,
    /// Physical cores with their own FMA units (hyper-thread siblings share one core's).
    pub cores: f64,
    /// One core's peak: `fma_units x 16 x clock`, multiply-adds per second.
    pub core_peak: f64,
    /// The machine's: `cores x core_peak`.
    pub peak: f64,
}

impl MachinePeak {
    /// Measure (about a second), timed by CPU time and the best of several runs: other
    /// processes only ever slow a run down, so the fastest is the least disturbed.
    pub fn measure() -> MachinePeak {
        let clock_ghz = (0..3)
            .map(|_| 0.5 / timed(|| clock_ghz(500_000_000)).2) // 5e8 dependent adds, one per cycle
            .fold(0.0f64, f64::max);
        let iterations = 5_000_000usize;
        let fma_one_thread = (0..9)
            .map(|_| (iterations * 24 * 16) as f64 / timed(|| fma_rate_one_thread(iterations)).2)
            .fold(0.0f64, f64::max);
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let (fma_all_threads_wall, fma_all_threads_cpu) = fma_rate_threads(threads, iterations);
        let fma_units = (fma_one_thread / 16.0 / (clock_ghz * 1e9)).round().max(1.0);
        let cores = (fma_all_threads_cpu / fma_one_thread).round().clamp(1.0, threads as f64);
        let core_peak = fma_units * 16.0 * clock_ghz * 1e9;
        MachinePeak {
            threads,
            clock_ghz,
            fma_one_thread,
            fma_all_threads_wall,
            fma_all_threads_cpu,
            fma_units,
            cores,
            core_peak,
            peak: cores * core_peak,
        }
    }
}

#[cfg(test)]
mod method_tests {
    use super::*;

    #[test]
    fn median_of_odd_even_and_none() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&mut []).is_nan());
    }

    #[test]
    fn timed_returns_the_result_and_both_times() {
        let ((), wall, _) = timed(|| std::thread::sleep(std::time::Duration::from_millis(50)));
        assert!(wall >= 0.05, "{wall}");
        let (sum, _, cpu) = timed(|| (0..20_000_000u64).map(std::hint::black_box).sum::<u64>());
        assert_eq!(sum, 20_000_000 * 19_999_999 / 2);
        assert!(cpu > 0.0, "{cpu}");
    }

    #[test]
    fn counting_allocator_counts_what_it_hands_out() {
        let a = CountingAlloc;
        reset_heap_peak();
        let before = heap_bytes();
        let layout = Layout::from_size_align(1 << 20, 8).unwrap();
        // SAFETY: a valid layout; the block is grown, shrunk and freed with matching layouts.
        unsafe {
            let p = a.alloc(layout);
            assert!(!p.is_null());
            assert!(heap_peak_bytes() >= before + (1 << 20));
            let p = a.realloc(p, layout, 2 << 20);
            assert!(heap_peak_bytes() >= before + (2 << 20));
            let p = a.realloc(p, Layout::from_size_align(2 << 20, 8).unwrap(), 1 << 10);
            a.dealloc(p, Layout::from_size_align(1 << 10, 8).unwrap());
        }
        // Other tests of this binary use the system allocator, not this one: the count is back.
        assert_eq!(heap_bytes(), before);
    }
}
