//! ln Γ, ψ (digamma) and ψ′ (trigamma) as differentiable candle operations: the evidential loss
//! of APPLI is written in them, and candle has none of the three.

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};

/// ψ′(x) = Σ_k 1/(x + k)², by recurrence up to x ≥ 10 and the asymptotic series beyond.
pub fn trigamma(mut x: f64) -> f64 {
    if x.is_nan() || x <= 0.0 && x == x.floor() {
        return f64::NAN;
    }
    let mut acc = 0.0;
    while x < 10.0 {
        acc += 1.0 / (x * x);
        x += 1.0;
    }
    let z = 1.0 / (x * x);
    // 1/x + 1/(2x²) + 1/(6x³) − 1/(30x⁵) + 1/(42x⁷) − 1/(30x⁹)
    acc + 1.0 / x + z / 2.0 + z / x * (1.0 / 6.0 - z * (1.0 / 30.0 - z * (1.0 / 42.0 - z / 30.0)))
}

pub fn digamma(x: f64) -> f64 {
    statrs::function::gamma::digamma(x)
}

pub fn ln_gamma(x: f64) -> f64 {
    statrs::function::gamma::ln_gamma(x)
}

#[derive(Clone, Copy)]
enum Fun {
    LnGamma,
    Digamma,
    Trigamma,
}

impl Fun {
    fn eval(self, x: f64) -> f64 {
        match self {
            Fun::LnGamma => ln_gamma(x),
            Fun::Digamma => digamma(x),
            Fun::Trigamma => trigamma(x),
        }
    }
}

impl CustomOp1 for Fun {
    fn name(&self) -> &'static str {
        match self {
            Fun::LnGamma => "ln-gamma",
            Fun::Digamma => "digamma",
            Fun::Trigamma => "trigamma",
        }
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let CpuStorage::F32(v) = storage else { candle_core::bail!("{}: f32 tensors only", self.name()) };
        let out: Vec<f32> = match layout.contiguous_offsets() {
            Some((a, b)) => v[a..b].iter().map(|&x| self.eval(x as f64) as f32).collect(),
            None => candle_core::bail!("{}: contiguous tensors only", self.name()),
        };
        Ok((CpuStorage::F32(out), layout.shape().clone()))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        // d lnΓ = ψ, d ψ = ψ′; ψ′ is never differentiated here.
        let derivative = match self {
            Fun::LnGamma => Fun::Digamma,
            Fun::Digamma => Fun::Trigamma,
            Fun::Trigamma => candle_core::bail!("trigamma has no gradient here"),
        };
        Ok(Some(grad.mul(&arg.contiguous()?.apply_op1(derivative)?)?))
    }
}

/// Elementwise ln Γ(x) with gradient ψ(x).
pub fn ln_gamma_t(x: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op1(Fun::LnGamma)
}

/// Elementwise ψ(x) with gradient ψ′(x).
pub fn digamma_t(x: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op1(Fun::Digamma)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    #[test]
    fn special_functions_match_known_values() {
        let euler = 0.577_215_664_901_532_9;
        assert!((digamma(1.0) + euler).abs() < 1e-12);
        assert!((digamma(3.0) - (1.5 - euler)).abs() < 1e-12); // ψ(n+1) = H_n − γ
        let pi2_6 = std::f64::consts::PI.powi(2) / 6.0;
        assert!((trigamma(1.0) - pi2_6).abs() < 1e-12);
        assert!((trigamma(2.0) - (pi2_6 - 1.0)).abs() < 1e-12);
        assert!((trigamma(0.5) - std::f64::consts::PI.powi(2) / 2.0).abs() < 1e-11);
        assert!((trigamma(40.0) - 0.025_315_103_841_291_32).abs() < 1e-12);
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-12);
    }

    #[test]
    fn gradients_are_the_next_function_down() {
        let x = Var::new(&[0.7f32, 1.0, 2.5, 9.0], &Device::Cpu).unwrap();
        let g = ln_gamma_t(x.as_tensor()).unwrap().sum_all().unwrap().backward().unwrap();
        let d = g.get(&x).unwrap().to_vec1::<f32>().unwrap();
        let g2 = digamma_t(x.as_tensor()).unwrap().sum_all().unwrap().backward().unwrap();
        let t = g2.get(&x).unwrap().to_vec1::<f32>().unwrap();
        for (i, &v) in [0.7f64, 1.0, 2.5, 9.0].iter().enumerate() {
            assert!((d[i] as f64 - digamma(v)).abs() < 1e-5);
            assert!((t[i] as f64 - trigamma(v)).abs() < 1e-5);
            // and a finite difference agrees with the analytic ψ′
            let fd = (digamma(v + 1e-5) - digamma(v - 1e-5)) / 2e-5;
            assert!((fd - trigamma(v)).abs() < 1e-5, "{v}: {fd} vs {}", trigamma(v));
        }
    }
}
