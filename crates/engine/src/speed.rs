//! Measuring the machine for the speed report: the core clock and the FMA throughput that an
//! ideal kernel reaches, so engine speeds can be stated as a share of the FMA peak.
//!
//! The peak of a CPU is `cores x FMA units per core x lanes x clock`. The clock is measured by
//! timing a chain of dependent integer additions (one per cycle on every x86-64 core of the
//! last decade); the FMA units by timing 24 independent chains of 512-bit FMAs (enough to
//! cover the latency), per thread and on all threads at once.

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
