//! CPU time used, from `getrusage`: the whole process (zenoh's own threads included) or the
//! calling thread (Linux). Returns `None` where the platform does not tell.

use std::time::Duration;

#[cfg(unix)]
fn rusage(who: libc::c_int) -> Option<Duration> {
    // SAFETY: `getrusage` writes a plain C struct that we own; a zeroed `rusage` is valid.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::getrusage(who, &mut u) };
    if rc != 0 {
        return None;
    }
    let tv = |t: libc::timeval| Duration::from_secs(t.tv_sec as u64) + Duration::from_micros(t.tv_usec as u64);
    Some(tv(u.ru_utime) + tv(u.ru_stime))
}

/// User plus system CPU time of the whole process so far.
pub fn process_cpu_time() -> Option<Duration> {
    #[cfg(unix)]
    {
        rusage(libc::RUSAGE_SELF)
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// User plus system CPU time of the calling thread so far (Linux only).
pub fn thread_cpu_time() -> Option<Duration> {
    #[cfg(target_os = "linux")]
    {
        rusage(libc::RUSAGE_THREAD)
    }
    #[cfg(not(target_os = "linux"))]
    {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_time_grows_with_work() {
        let (Some(p0), Some(t0)) = (process_cpu_time(), thread_cpu_time().or(Some(Duration::ZERO))) else {
            return;
        };
        let mut x = 0u64;
        let start = std::time::Instant::now();
        while start.elapsed() < Duration::from_millis(30) {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(std::hint::black_box(1));
        }
        std::hint::black_box(x);
        assert!(process_cpu_time().unwrap() > p0);
        if let Some(t1) = thread_cpu_time() {
            assert!(t1 >= t0);
        }
    }
}
