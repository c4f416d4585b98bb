//! IIR design as scipy does it: analog prototype, frequency transformation with pre-warped
//! edges, bilinear transform and "nearest" pairing into second-order sections.

use crate::{Band, FilterError, Section, C};

/// Analog prototype or digital filter as zeros, poles and gain.
#[derive(Debug, Clone, PartialEq)]
struct Zpk {
    z: Vec<C>,
    p: Vec<C>,
    k: f64,
}

fn buttap(n: usize) -> Zpk {
    let p = (0..n)
        .map(|i| {
            let m = -(n as f64) + 1.0 + 2.0 * i as f64;
            -C::new(0.0, std::f64::consts::PI * m / (2.0 * n as f64)).exp()
        })
        .collect();
    Zpk {
        z: Vec::new(),
        p,
        k: 1.0,
    }
}

fn cheb2ap(n: usize, rs_db: f64) -> Zpk {
    let nf = n as f64;
    let de = 1.0 / (10f64.powf(0.1 * rs_db) - 1.0).sqrt();
    let mu = (1.0 / de).asinh() / nf;
    // Zeros: m runs over −N+1, …, N−1 in steps of 2, without 0 when N is odd.
    let ms: Vec<f64> = if n % 2 == 1 {
        (0..n)
            .map(|i| -nf + 1.0 + 2.0 * i as f64)
            .filter(|m| *m != 0.0)
            .collect()
    } else {
        (0..n).map(|i| -nf + 1.0 + 2.0 * i as f64).collect()
    };
    let z: Vec<C> = ms
        .iter()
        .map(|m| {
            let s = (m * std::f64::consts::PI / (2.0 * nf)).sin();
            // −conj(j / s) = j / s
            -(C::new(0.0, 1.0) / s).conj()
        })
        .collect();
    let p: Vec<C> = (0..n)
        .map(|i| {
            let m = -nf + 1.0 + 2.0 * i as f64;
            let q = -C::new(0.0, std::f64::consts::PI * m / (2.0 * nf)).exp();
            let q = C::new(mu.sinh() * q.re, mu.cosh() * q.im);
            C::new(1.0, 0.0) / q
        })
        .collect();
    let num = p.iter().fold(C::new(1.0, 0.0), |acc, v| acc * -v);
    let den = z.iter().fold(C::new(1.0, 0.0), |acc, v| acc * -v);
    Zpk {
        z,
        p,
        k: (num / den).re,
    }
}

/// Principal complex square root with C99 `csqrt` branch rules (the sign of a zero imaginary
/// part picks the side of the cut), as numpy computes it.
fn csqrt(v: C) -> C {
    if v.re == 0.0 && v.im == 0.0 {
        return C::new(0.0, v.im);
    }
    let t = ((v.re.abs() + v.norm()) / 2.0).sqrt();
    if v.re >= 0.0 {
        C::new(t, v.im / (2.0 * t))
    } else {
        C::new(v.im.abs() / (2.0 * t), t.copysign(v.im))
    }
}

fn prod(v: &[C]) -> C {
    v.iter().fold(C::new(1.0, 0.0), |acc, x| acc * x)
}

fn lp2lp(f: Zpk, wo: f64) -> Zpk {
    let degree = f.p.len() as i32 - f.z.len() as i32;
    Zpk {
        z: f.z.iter().map(|z| z * wo).collect(),
        p: f.p.iter().map(|p| p * wo).collect(),
        k: f.k * wo.powi(degree),
    }
}

fn lp2hp(f: Zpk, wo: f64) -> Zpk {
    let degree = f.p.len() - f.z.len();
    let neg = |v: &[C]| v.iter().map(|x| -x).collect::<Vec<_>>();
    let k = f.k * (prod(&neg(&f.z)) / prod(&neg(&f.p))).re;
    let mut z: Vec<C> = f.z.iter().map(|z| C::new(wo, 0.0) / z).collect();
    z.extend(std::iter::repeat_n(C::new(0.0, 0.0), degree));
    Zpk {
        z,
        p: f.p.iter().map(|p| C::new(wo, 0.0) / p).collect(),
        k,
    }
}

fn lp2bp(f: Zpk, wo: f64, bw: f64) -> Zpk {
    let degree = f.p.len() - f.z.len();
    let split = |v: &[C]| {
        let lp: Vec<C> = v.iter().map(|x| x * bw / 2.0).collect();
        let plus = lp.iter().map(|x| x + csqrt(x * x - wo * wo));
        let minus = lp.iter().map(|x| x - csqrt(x * x - wo * wo));
        plus.chain(minus).collect::<Vec<C>>()
    };
    let mut z = split(&f.z);
    z.extend(std::iter::repeat_n(C::new(0.0, 0.0), degree));
    Zpk {
        z,
        p: split(&f.p),
        k: f.k * bw.powi(degree as i32),
    }
}

fn lp2bs(f: Zpk, wo: f64, bw: f64) -> Zpk {
    let degree = f.p.len() - f.z.len();
    let neg = |v: &[C]| v.iter().map(|x| -x).collect::<Vec<_>>();
    let k = f.k * (prod(&neg(&f.z)) / prod(&neg(&f.p))).re;
    let split = |v: &[C]| {
        let hp: Vec<C> = v.iter().map(|x| C::new(bw / 2.0, 0.0) / x).collect();
        let plus = hp.iter().map(|x| x + csqrt(x * x - wo * wo));
        let minus = hp.iter().map(|x| x - csqrt(x * x - wo * wo));
        plus.chain(minus).collect::<Vec<C>>()
    };
    let mut z = split(&f.z);
    z.extend(std::iter::repeat_n(C::new(0.0, wo), degree));
    z.extend(std::iter::repeat_n(C::new(0.0, -wo), degree));
    Zpk {
        z,
        p: split(&f.p),
        k,
    }
}

fn bilinear(f: Zpk, fs: f64) -> Zpk {
    let degree = f.p.len() - f.z.len();
    let fs2 = C::new(2.0 * fs, 0.0);
    let mut z: Vec<C> = f.z.iter().map(|z| (fs2 + z) / (fs2 - z)).collect();
    z.extend(std::iter::repeat_n(C::new(-1.0, 0.0), degree));
    let p = f.p.iter().map(|p| (fs2 + p) / (fs2 - p)).collect();
    let num: Vec<C> = f.z.iter().map(|z| fs2 - z).collect();
    let den: Vec<C> = f.p.iter().map(|p| fs2 - p).collect();
    Zpk {
        z,
        p,
        k: f.k * (prod(&num) / prod(&den)).re,
    }
}

/// Splits roots into one of each complex-conjugate pair (positive imaginary part) and the
/// real ones, sorted as scipy's `_cplxreal` sorts them.
fn cplxreal(v: &[C]) -> (Vec<C>, Vec<f64>) {
    let tol = 100.0 * f64::EPSILON;
    let mut v = v.to_vec();
    v.sort_by(|a, b| {
        a.re.total_cmp(&b.re)
            .then(a.im.abs().total_cmp(&b.im.abs()))
    });
    let real: Vec<f64> = v
        .iter()
        .filter(|x| x.im.abs() <= tol * x.norm())
        .map(|x| x.re)
        .collect();
    let complex: Vec<C> = v
        .into_iter()
        .filter(|x| x.im.abs() > tol * x.norm())
        .collect();
    let mut pos: Vec<C> = complex.iter().copied().filter(|x| x.im > 0.0).collect();
    let mut neg: Vec<C> = complex.iter().copied().filter(|x| x.im < 0.0).collect();
    // Within runs of equal real part, order by |imag|.
    let mut start = 0;
    while start < pos.len() {
        let mut stop = start + 1;
        while stop < pos.len() && pos[stop].re - pos[stop - 1].re <= tol * pos[stop - 1].norm() {
            stop += 1;
        }
        pos[start..stop].sort_by(|a, b| a.im.abs().total_cmp(&b.im.abs()));
        if stop <= neg.len() {
            neg[start..stop].sort_by(|a, b| a.im.abs().total_cmp(&b.im.abs()));
        }
        start = stop;
    }
    let paired = pos
        .iter()
        .zip(&neg)
        .map(|(p, n)| (p + n.conj()) / 2.0)
        .collect();
    (paired, real)
}

fn is_real(v: C) -> bool {
    v.im == 0.0
}

fn nearest(from: &[C], to: C, which: Which) -> Option<usize> {
    let mut order: Vec<usize> = (0..from.len()).collect();
    order.sort_by(|&a, &b| (from[a] - to).norm().total_cmp(&(from[b] - to).norm()));
    order.into_iter().find(|&i| match which {
        Which::Any => true,
        Which::Real => is_real(from[i]),
        Which::Complex => !is_real(from[i]),
    })
}

#[derive(Clone, Copy)]
enum Which {
    Any,
    Real,
    Complex,
}

/// The monic polynomial with these roots, highest power first (numpy's `poly`, real part).
fn poly(roots: &[C]) -> Vec<f64> {
    let mut c = vec![C::new(1.0, 0.0)];
    for r in roots {
        let mut next = vec![C::new(0.0, 0.0); c.len() + 1];
        for (i, v) in c.iter().enumerate() {
            next[i] += v;
            next[i + 1] += v * -r;
        }
        c = next;
    }
    c.iter().map(|v| v.re).collect()
}

fn section(z: &[C], p: &[C]) -> Section {
    let (b, a) = (poly(z), poly(p));
    let mut s = [0.0; 6];
    s[3 - b.len()..3].copy_from_slice(&b);
    s[6 - a.len()..6].copy_from_slice(&a);
    s
}

/// scipy's `zpk2sos` with `pairing='nearest'` for a digital filter.
fn zpk2sos(f: Zpk) -> Vec<Section> {
    let Zpk { mut z, mut p, k } = f;
    if z.is_empty() && p.is_empty() {
        return vec![[k, 0.0, 0.0, 1.0, 0.0, 0.0]];
    }
    let zero = C::new(0.0, 0.0);
    while p.len() < z.len() {
        p.push(zero);
    }
    while z.len() < p.len() {
        z.push(zero);
    }
    let n_sections = p.len().div_ceil(2);
    if p.len() % 2 == 1 {
        p.push(zero);
        z.push(zero);
    }
    let join = |(c, r): (Vec<C>, Vec<f64>)| {
        c.into_iter()
            .chain(r.into_iter().map(|v| C::new(v, 0.0)))
            .collect::<Vec<C>>()
    };
    let mut z = join(cplxreal(&z));
    let mut p = join(cplxreal(&p));
    let worst = |v: &[C]| {
        (0..v.len())
            .min_by(|&a, &b| {
                (1.0 - v[a].norm())
                    .abs()
                    .total_cmp(&(1.0 - v[b].norm()).abs())
            })
            .unwrap_or(0)
    };
    let mut sos = vec![[0.0; 6]; n_sections];
    for si in (0..n_sections).rev() {
        if p.is_empty() {
            break;
        }
        let p1 = p.remove(worst(&p));
        let reals_left = p.iter().filter(|v| is_real(**v)).count();
        if is_real(p1) && reals_left == 0 {
            // The last real pole: pair it with the nearest real zero and a pole/zero at 0.
            let z1 = nearest(&z, p1, Which::Real)
                .map(|i| z.remove(i))
                .unwrap_or(zero);
            sos[si] = section(&[z1, zero], &[p1, zero]);
        } else if p.len() + 1 == z.len()
            && !is_real(p1)
            && reals_left == 1
            && z.iter().filter(|v| is_real(**v)).count() == 1
        {
            // One real pole and one real zero left: this complex pole takes a complex zero.
            let z1 = nearest(&z, p1, Which::Complex)
                .map(|i| z.remove(i))
                .unwrap_or(zero);
            sos[si] = section(&[z1, z1.conj()], &[p1, p1.conj()]);
        } else {
            let p2 = if is_real(p1) {
                let real_idx: Vec<usize> = (0..p.len()).filter(|&i| is_real(p[i])).collect();
                let reals: Vec<C> = real_idx.iter().map(|&i| p[i]).collect();
                p.remove(real_idx[worst(&reals)])
            } else {
                p1.conj()
            };
            if z.is_empty() {
                sos[si] = section(&[], &[p1, p2]);
            } else {
                let z1 = nearest(&z, p1, Which::Any)
                    .map(|i| z.remove(i))
                    .unwrap_or(zero);
                if !is_real(z1) {
                    sos[si] = section(&[z1, z1.conj()], &[p1, p2]);
                } else if let Some(i) = nearest(&z, p1, Which::Real) {
                    let z2 = z.remove(i);
                    sos[si] = section(&[z1, z2], &[p1, p2]);
                } else {
                    sos[si] = section(&[z1], &[p1, p2]);
                }
            }
        }
    }
    for v in sos[0].iter_mut().take(3) {
        *v *= k;
    }
    sos
}

fn design(prototype: Zpk, band: Band, fs_hz: f64) -> Result<Vec<Section>, FilterError> {
    let nyquist = fs_hz / 2.0;
    let ok = |f: f64| f > 0.0 && f < nyquist;
    let edges_ok = match band {
        Band::LowPass(f) | Band::HighPass(f) => ok(f),
        Band::BandPass(a, b) | Band::BandStop(a, b) => ok(a) && ok(b) && a < b,
    };
    if !edges_ok || !fs_hz.is_finite() {
        return Err(FilterError::BadEdges {
            nyquist_hz: nyquist,
        });
    }
    // Normalised to Nyquist = 1, pre-warped for the bilinear transform at fs = 2.
    let warp = |f: f64| 4.0 * (std::f64::consts::PI * (f / nyquist) / 2.0).tan();
    let analog = match band {
        Band::LowPass(f) => lp2lp(prototype, warp(f)),
        Band::HighPass(f) => lp2hp(prototype, warp(f)),
        Band::BandPass(a, b) => {
            let (w1, w2) = (warp(a), warp(b));
            lp2bp(prototype, (w1 * w2).sqrt(), w2 - w1)
        }
        Band::BandStop(a, b) => {
            let (w1, w2) = (warp(a), warp(b));
            lp2bs(prototype, (w1 * w2).sqrt(), w2 - w1)
        }
    };
    Ok(zpk2sos(bilinear(analog, 2.0)))
}

/// A Butterworth filter of `order` (per band edge), like `scipy.signal.butter(order, Wn,
/// btype, fs=fs_hz, output='sos')`.
pub fn butter(order: usize, band: Band, fs_hz: f64) -> Result<Vec<Section>, FilterError> {
    if order == 0 {
        return Err(FilterError::BadOrder);
    }
    design(buttap(order), band, fs_hz)
}

/// A Chebyshev type II filter with `stop_db` of stop-band attenuation, like
/// `scipy.signal.cheby2(order, rs, Wn, btype, fs=fs_hz, output='sos')`; the edges are where
/// the attenuation first reaches `stop_db`.
pub fn cheby2(
    order: usize,
    stop_db: f64,
    band: Band,
    fs_hz: f64,
) -> Result<Vec<Section>, FilterError> {
    if order == 0 {
        return Err(FilterError::BadOrder);
    }
    if !(stop_db.is_finite() && stop_db > 0.0) {
        return Err(FilterError::BadAttenuation);
    }
    design(cheb2ap(order, stop_db), band, fs_hz)
}

/// A second-order notch at `f0_hz` with quality factor `q` (−3 dB width f0 / Q), like
/// `scipy.signal.iirnotch(f0, Q, fs)`, as one section.
pub fn notch(f0_hz: f64, q: f64, fs_hz: f64) -> Result<Section, FilterError> {
    let nyquist = fs_hz / 2.0;
    if !(f0_hz > 0.0 && f0_hz < nyquist && q > 0.0) {
        return Err(FilterError::BadEdges {
            nyquist_hz: nyquist,
        });
    }
    let w0 = 2.0 * f0_hz / fs_hz;
    let bw = w0 / q * std::f64::consts::PI;
    let w0 = w0 * std::f64::consts::PI;
    let gb = 1.0 / 2f64.sqrt();
    let beta = ((1.0 - gb * gb).sqrt() / gb) * (bw / 2.0).tan();
    let gain = 1.0 / (1.0 + beta);
    Ok([
        gain,
        gain * -2.0 * w0.cos(),
        gain,
        1.0,
        -2.0 * gain * w0.cos(),
        2.0 * gain - 1.0,
    ])
}

/// The pass and stop edges of a filter whose order is to be found, Hz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Edges {
    /// Pass below `pass_hz`, stop above `stop_hz` (> `pass_hz`).
    LowPass {
        /// Pass-band edge.
        pass_hz: f64,
        /// Stop-band edge.
        stop_hz: f64,
    },
    /// Pass above `pass_hz`, stop below `stop_hz` (< `pass_hz`).
    HighPass {
        /// Pass-band edge.
        pass_hz: f64,
        /// Stop-band edge.
        stop_hz: f64,
    },
    /// Pass between `pass_hz`, stop outside `stop_hz` (which enclose it).
    BandPass {
        /// Pass-band edges.
        pass_hz: (f64, f64),
        /// Stop-band edges.
        stop_hz: (f64, f64),
    },
}

/// The lowest order of a Chebyshev type II filter that loses at most `pass_db` in the pass
/// band and at least `stop_db` in the stop band, and the band to design it with (its natural
/// frequencies), like `scipy.signal.cheb2ord(wp, ws, gpass, gstop, fs=fs)`: feed both to
/// [`cheby2`] (`cheby2(order, stop_db, band, fs_hz)`).
///
/// ```
/// use msas_dsp::{cheb2ord, Edges, Band};
/// let (order, band) = cheb2ord(Edges::HighPass { pass_hz: 1.0, stop_hz: 0.5 }, 1.0, 40.0, 200.0).unwrap();
/// assert_eq!(order, 5);
/// let Band::HighPass(wn) = band else { panic!() };
/// assert!(wn < 1.0 && wn > 0.5);
/// ```
pub fn cheb2ord(
    edges: Edges,
    pass_db: f64,
    stop_db: f64,
    fs_hz: f64,
) -> Result<(usize, Band), FilterError> {
    let nyquist_hz = fs_hz / 2.0;
    let bad = FilterError::BadEdges { nyquist_hz };
    if !(pass_db > 0.0 && stop_db > pass_db) {
        return Err(FilterError::BadAttenuation);
    }
    let inside = |f: f64| f > 0.0 && f < nyquist_hz;
    // Pre-warped edges, as the bilinear transform will see them.
    let warp = |f: f64| (std::f64::consts::PI * f / fs_hz).tan();
    let unwarp = |w: f64| w.atan() * fs_hz / std::f64::consts::PI;
    let g_stop = 10f64.powf(0.1 * stop_db);
    let g_pass = 10f64.powf(0.1 * pass_db);
    let v_pass_stop = ((g_stop - 1.0) / (g_pass - 1.0)).sqrt().acosh();
    let order_for = |nat: f64| (v_pass_stop / nat.acosh()).ceil().max(1.0) as usize;
    // Where the prototype's response is -pass_db.
    let new_freq = |order: usize| 1.0 / (v_pass_stop / order as f64).cosh();
    match edges {
        Edges::LowPass { pass_hz, stop_hz } => {
            if !(inside(pass_hz) && inside(stop_hz) && pass_hz < stop_hz) {
                return Err(bad);
            }
            let (passb, stopb) = (warp(pass_hz), warp(stop_hz));
            let order = order_for(stopb / passb);
            Ok((order, Band::LowPass(unwarp(passb / new_freq(order)))))
        }
        Edges::HighPass { pass_hz, stop_hz } => {
            if !(inside(pass_hz) && inside(stop_hz) && stop_hz < pass_hz) {
                return Err(bad);
            }
            let (passb, stopb) = (warp(pass_hz), warp(stop_hz));
            let order = order_for(passb / stopb);
            Ok((order, Band::HighPass(unwarp(passb * new_freq(order)))))
        }
        Edges::BandPass { pass_hz, stop_hz } => {
            let ok = [pass_hz.0, pass_hz.1, stop_hz.0, stop_hz.1]
                .into_iter()
                .all(inside)
                && stop_hz.0 < pass_hz.0
                && pass_hz.0 < pass_hz.1
                && pass_hz.1 < stop_hz.1;
            if !ok {
                return Err(bad);
            }
            let (p0, p1) = (warp(pass_hz.0), warp(pass_hz.1));
            let nat = [warp(stop_hz.0), warp(stop_hz.1)]
                .map(|s| ((s * s - p0 * p1) / (s * (p0 - p1))).abs())
                .into_iter()
                .fold(f64::INFINITY, f64::min);
            let order = order_for(nat);
            let w = new_freq(order);
            let n0 = (p0 - p1) / (2.0 * w) + ((p1 - p0).powi(2) / (4.0 * w * w) + p1 * p0).sqrt();
            let n1 = p0 * p1 / n0;
            Ok((
                order,
                Band::BandPass(unwarp(n0.min(n1)), unwarp(n0.max(n1))),
            ))
        }
    }
}

/// The band the neighbouring-train chain passes, Hz (thesis §5.1: 1 to 5 Hz).
pub const NEIGHBOR_PASS_HZ: (f64, f64) = (1.0, 5.0);
/// Where its high- and low-pass reach their stop band, Hz: an octave below the pass band,
/// 40 % above it.
pub const NEIGHBOR_STOP_HZ: (f64, f64) = (0.5, 7.0);
/// Largest loss in the pass band, dB.
pub const NEIGHBOR_PASS_DB: f64 = 1.0;

/// The thesis's chain for the neighbouring-train analysis (chapter 5) at `fs_hz`: Chebyshev
/// II band-stops at every harmonic of the traction current below Nyquist (±1 Hz, order 4,
/// 40 dB), then a high-pass and a low-pass (Chebyshev II, 40 dB) whose orders and natural
/// frequencies [`cheb2ord`] finds so that [`NEIGHBOR_PASS_HZ`] passes with at most
/// [`NEIGHBOR_PASS_DB`] of loss and [`NEIGHBOR_STOP_HZ`] is 40 dB down (at 200 Hz: orders 5
/// and 7).
pub fn neighbor_train_chain(fs_hz: f64, traction_hz: f64) -> Result<Vec<Section>, FilterError> {
    let mut sos = Vec::new();
    let mut h = 1.0;
    while h * traction_hz + 1.0 < fs_hz / 2.0 {
        let f = h * traction_hz;
        if f > 1.0 {
            sos.extend(cheby2(4, 40.0, Band::BandStop(f - 1.0, f + 1.0), fs_hz)?);
        }
        h += 1.0;
    }
    let (pass, stop) = (NEIGHBOR_PASS_HZ, NEIGHBOR_STOP_HZ);
    for edges in [
        Edges::HighPass {
            pass_hz: pass.0,
            stop_hz: stop.0,
        },
        Edges::LowPass {
            pass_hz: pass.1,
            stop_hz: stop.1,
        },
    ] {
        let (order, band) = cheb2ord(edges, NEIGHBOR_PASS_DB, 40.0, fs_hz)?;
        sos.extend(cheby2(order, 40.0, band, fs_hz)?);
    }
    Ok(sos)
}
