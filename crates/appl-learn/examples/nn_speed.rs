use candle_core::{D, DType, Device, Tensor};
use candle_nn::{AdamW, Module, Optimizer, ParamsAdamW, VarBuilder, VarMap, linear};
use std::time::Instant;

fn main() -> candle_core::Result<()> {
    let dev = Device::Cpu;
    let vm = VarMap::new();
    let vb = VarBuilder::from_varmap(&vm, DType::F32, &dev);
    let l1 = linear(721, 128, vb.pp("l1"))?;
    let l2 = linear(128, 128, vb.pp("l2"))?;
    let l3 = linear(128, 7, vb.pp("l3"))?;
    let mut opt = AdamW::new(vm.all_vars(), ParamsAdamW { lr: 1e-3, weight_decay: 0.0, ..Default::default() })?;
    let b = 256;
    let x: Vec<f32> = (0..b * 721).map(|i| ((i * 7919) % 1000) as f32 / 1000.0).collect();
    let x = Tensor::from_vec(x, (b, 721), &dev)?;
    let y: Vec<u32> = (0..b as u32).map(|i| i % 7).collect();
    let y = Tensor::from_vec(y, b, &dev)?;
    let step = |opt: &mut AdamW| -> candle_core::Result<()> {
        let h = l1.forward(&x)?.relu()?;
        let h = l2.forward(&h)?.relu()?;
        let logits = l3.forward(&h)?;
        let loss = candle_nn::loss::cross_entropy(&logits, &y)?;
        opt.backward_step(&loss)
    };
    for _ in 0..20 {
        step(&mut opt)?;
    }
    let n = 300;
    let t = Instant::now();
    for _ in 0..n {
        step(&mut opt)?;
    }
    let dt = t.elapsed().as_secs_f64();
    println!("train b256: {:.1} steps/s", n as f64 / dt);
    let x1 = x.narrow(0, 0, 1)?;
    let t = Instant::now();
    for _ in 0..2000 {
        let h = l1.forward(&x1)?.relu()?;
        let h = l2.forward(&h)?.relu()?;
        let _ = l3.forward(&h)?.max(D::Minus1)?;
    }
    println!("infer b1: {:.1} us", t.elapsed().as_secs_f64() / 2000.0 * 1e6);
    Ok(())
}
