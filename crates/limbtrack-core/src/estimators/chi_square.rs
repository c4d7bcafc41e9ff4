//! Chi-square quantiles for the tests of a reading against its prediction: the gate's (3
//! degrees of freedom a channel, 1 a heading), the magnetometers' disturbance test (2) and the
//! start's test of the fields' agreement (2 a magnetometer), by bisection of closed-form CDFs.

/// CDF of the chi-square distribution with 3 degrees of freedom (closed form).
fn chi_square_3_cdf(x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    erf((x / 2.0).sqrt()) - (2.0 * x / std::f64::consts::PI).sqrt() * (-x / 2.0).exp()
}

/// CDF of the chi-square distribution with 1 degree of freedom.
fn chi_square_1_cdf(x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    erf((x / 2.0).sqrt())
}

/// Error function (Abramowitz-Stegun 7.1.26 is too coarse for far tails; this series and
/// continued fraction pair is accurate to ~1e-15 on the range a gate uses).
fn erf(x: f64) -> f64 {
    if x < 2.5 {
        // Maclaurin series.
        let (mut term, mut sum, x2) = (x, x, x * x);
        for k in 1..60 {
            term *= -x2 / k as f64;
            sum += term / (2 * k + 1) as f64;
        }
        sum * 2.0 / std::f64::consts::PI.sqrt()
    } else {
        // Continued fraction of erfc, evaluated from the tail (Lentz is unnecessary here).
        let mut f = 0.0;
        for k in (1..60).rev() {
            f = (k as f64 / 2.0) / (x + f);
        }
        1.0 - (-x * x).exp() / (std::f64::consts::PI.sqrt() * (x + f))
    }
}

/// CDF of the chi-square distribution with an even number `dof` of degrees of freedom:
/// 1 - exp(-x/2) sum_{i < dof/2} (x/2)^i / i!.
fn chi_square_even_cdf(dof: usize, x: f64) -> f64 {
    let (mut term, mut sum) = (1.0, 1.0);
    for i in 1..dof / 2 {
        term *= x / 2.0 / i as f64;
        sum += term;
    }
    1.0 - (-x / 2.0).exp() * sum
}

/// The quantile of probability `p` of a CDF increasing on [0, 1e4], by bisection.
fn quantile(cdf: impl Fn(f64) -> f64, p: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 1e4);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

pub fn quantile_3(p: f64) -> f64 {
    quantile(chi_square_3_cdf, p)
}

/// Quantile of the chi-square distribution with an even number `dof` of degrees of freedom.
pub fn even_quantile(dof: usize, p: f64) -> f64 {
    quantile(|x| chi_square_even_cdf(dof, x), p)
}

/// Quantile of the chi-square distribution with 1 degree of freedom.
pub fn quantile_1(p: f64) -> f64 {
    quantile(chi_square_1_cdf, p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chi_square_quantiles_match_tables() {
        // Standard table values for 3 degrees of freedom.
        for (p, x) in [(0.95, 7.814727903251178), (0.99, 11.344866730144373), (0.9999, 21.107513157605)] {
            assert!((quantile_3(p) - x).abs() < 1e-6, "p = {p}: {}", quantile_3(p));
        }
        for (p, x) in [(0.95, 3.841458820694124), (0.9999, 15.136705226623606)] {
            let got = quantile_1(p);
            assert!((got - x).abs() < 1e-6, "p = {p}, 1 degree of freedom: {got}");
        }
        for (dof, x) in [(2, 18.420680743952367), (4, 23.51274244), (6, 27.85634124)] {
            let got = even_quantile(dof, 0.9999);
            assert!((got - x).abs() < 1e-6, "{dof} degrees of freedom: {got}");
        }
    }
}
