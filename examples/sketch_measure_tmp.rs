// TEMPORARY measurement program (to be deleted).
use bendfield::io::png::{read_rgb, read_mask, write_rgb8};
use bendfield::io::npy::read_f32;
use bendfield::sketch::*;
use std::path::Path;
use std::time::Instant;

fn ang(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::PI);
    d.min(std::f64::consts::PI - d).to_degrees()
}
fn stats(e: &mut Vec<f64>) -> (f64, f64, f64, f64, usize) {
    e.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let n = e.len();
    let mean = e.iter().sum::<f64>() / n as f64;
    (e[n / 2], mean, e[(n as f64 * 0.95) as usize], e[n - 1], n)
}
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let sigma_s: f64 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(3.0);
    let sigma_r: f64 = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(2.0);
    for filter in [TensorFilter::DominantBilateral, TensorFilter::Bilateral, TensorFilter::Gaussian] {
        for name in ["cylinder", "wave"] {
            let d = Path::new("/work/shared/gt/scenes").join(name);
            let sk = read_rgb(&d.join("sketch.png")).unwrap();
            let mask = read_mask(&d.join("mask.png")).unwrap();
            let gt = read_f32(&d.join("gt/theta.npy")).unwrap();
            let p = StrokeParams { sigma_s, sigma_r, ..Default::default() };
            let t0 = Instant::now();
            let a = analyze_with_filter(&sk, &mask, None, &p, filter).unwrap();
            let dt = t0.elapsed().as_secs_f64();
            let mut e = vec![];
            let mut wsum = 0.0; let mut wesum = 0.0;
            for i in 0..a.width * a.height {
                let g = gt.data[i] as f64;
                if g.is_finite() && a.theta[i].is_finite() {
                    let err = ang(a.theta[i], g);
                    e.push(err);
                    wsum += a.weight[i]; wesum += a.weight[i] * err;
                }
            }
            if filter == TensorFilter::DominantBilateral {
                let mut img = vec![255u8; 3*a.width*a.height];
                for i in 0..a.width*a.height {
                    let g = gt.data[i] as f64;
                    if mask.inside[i] { img[3*i]=230; img[3*i+1]=230; img[3*i+2]=230; }
                    if a.discontinuity[i] { img[3*i]=0; img[3*i+1]=0; img[3*i+2]=0; }
                    if a.theta[i].is_finite() { img[3*i]=150; img[3*i+1]=150; img[3*i+2]=255; }
                    if g.is_finite() && a.theta[i].is_finite() {
                        let err = ang(a.theta[i], g);
                        let v = (err / 10.0).min(1.0);
                        img[3*i] = (255.0*v) as u8; img[3*i+1] = (255.0*(1.0-v)) as u8; img[3*i+2]=0;
                    }
                }
                write_rgb8(&Path::new(&format!("/tmp/err_{name}.png")), a.width, a.height, &img).unwrap();
            }
            if std::env::var("BF_PATCH").is_ok() && name == "wave" {
                // crossing near (200,200): find pixel with max error within the centre
                let mut best = (0.0, 0);
                for r in 180..220 { for c in 180..220 { let i = r*a.width+c; let g = gt.data[i] as f64;
                    if g.is_finite() && a.theta[i].is_finite() { let e = ang(a.theta[i], g); if e > best.0 { best = (e, i); } } } }
                println!("{filter:?} patch at {} {}", best.1 % a.width, best.1 / a.width);
                patch(&a, &gt.data, best.1 % a.width, best.1 / a.width, 6);
            }
            let gtn = gt.data.iter().filter(|v| v.is_finite()).count();
            let (med, mean, p95, max, n) = stats(&mut e);
            for th in [2.0, 5.0, 10.0, 20.0, 45.0] {
                let c = e.iter().filter(|&&x| x > th).count();
                let s: f64 = e.iter().filter(|&&x| x > th).sum::<f64>() / n as f64;
                print!(" >{th}: {c} px contributes {s:.2};");
            }
            println!();
            println!("{filter:?} {name} sigma_s {sigma_s} sigma_r {sigma_r}: kind {:?} constrained {} gt {gtn} both {n}: median {med:.3} mean {mean:.3} wmean {:.3} p95 {p95:.2} max {max:.1} deg; {dt:.3}s",
                a.kind, a.constrained_pixels, wesum / wsum);
            if filter == TensorFilter::DominantBilateral {
                let pic = orientation_picture(&sk, &a);
                write_rgb8(&Path::new(&format!("/tmp/orient_{name}.png")), a.width, a.height, &pic).unwrap();
            }
        }
    }
    if std::env::var("BF_SYNTH").is_ok() { synth_check(); return; }
    if let Ok(n) = std::env::var("BF_VAC") { let sk = read_rgb(Path::new("/work/shared/sketches/vacuum/layers/l1.png")).unwrap(); let mask = read_mask(Path::new("/work/shared/sketches/vacuum/layers/l1_mask.png")).unwrap(); let ss: f64 = n.parse().unwrap(); let mut best = 1e9f64; for _ in 0..5 { let t0 = Instant::now(); let a = analyze(&sk, &mask, None, &StrokeParams::with_sigma_s(ss)).unwrap(); best = best.min(t0.elapsed().as_secs_f64()); std::hint::black_box(a); } println!("vacuum sigma_s {ss}: best of 5 {best:.3}s"); return; }
    // vacuum timing
    let sk = read_rgb(Path::new("/work/shared/sketches/vacuum/layers/l1.png")).unwrap();
    let mask = read_mask(Path::new("/work/shared/sketches/vacuum/layers/l1_mask.png")).unwrap();
    let p = StrokeParams::default();
    for filter in [TensorFilter::DominantBilateral, TensorFilter::DominantBilateral, TensorFilter::Bilateral, TensorFilter::Gaussian] {
        let t0 = Instant::now();
        let a = analyze_with_filter(&sk, &mask, None, &p, filter).unwrap();
        print!("{filter:?} ");
        println!("vacuum l1: kind {:?} constrained {} in {:.3}s", a.kind, a.constrained_pixels, t0.elapsed().as_secs_f64());
        let pic = orientation_picture(&sk, &a);
        write_rgb8(Path::new("/tmp/orient_vacuum_l1.png"), a.width, a.height, &pic).unwrap();
    }
}
#[allow(dead_code)]
pub fn patch(a: &StrokeAnalysis, gt: &[f32], c0: usize, r0: usize, rad: usize) {
    for r in r0 - rad..=r0 + rad {
        let mut line = String::new();
        for c in c0 - rad..=c0 + rad {
            let i = r * a.width + c;
            let g = gt[i] as f64;
            let t = a.theta[i];
            if g.is_finite() && t.is_finite() {
                line += &format!("{:3.0}/{:3.0} ", g.to_degrees(), t.to_degrees());
            } else if t.is_finite() {
                line += &format!("  -/{:3.0} ", t.to_degrees());
            } else {
                line += "   .    ";
            }
        }
        println!("{line}");
    }
}
#[allow(dead_code)]
pub fn synth_check() {
    use bendfield::synth::{generate, SceneKind, SceneParams};
    for size in [200usize, 300, 400] {
        for kind in [SceneKind::Cylinder, SceneKind::Wave] {
            let t0 = Instant::now();
            let sc = generate(&SceneParams::new(kind, size, size)).unwrap();
            let tg = t0.elapsed().as_secs_f64();
            let sk = rgb_image_from_bytes(size, size, &sc.sketch_rgb).unwrap();
            for filter in [TensorFilter::DominantBilateral, TensorFilter::Bilateral, TensorFilter::Gaussian] {
                let a = analyze_with_filter(&sk, &sc.mask, None, &StrokeParams::with_sigma_s(3.0), filter).unwrap();
                let mut e = vec![];
                for i in 0..size * size {
                    if sc.theta[i].is_finite() && a.theta[i].is_finite() { e.push(ang(a.theta[i], sc.theta[i])); }
                }
                let gtn = sc.theta.iter().filter(|v| v.is_finite()).count();
                if size == 200 && filter == TensorFilter::DominantBilateral {
                    let mut img = vec![255u8; 3*size*size];
                    for i in 0..size*size {
                        if sc.mask.inside[i] { img[3*i]=230; img[3*i+1]=230; img[3*i+2]=230; }
                        if a.discontinuity[i] { img[3*i]=0; img[3*i+1]=0; img[3*i+2]=0; }
                        if a.theta[i].is_finite() { img[3*i]=150; img[3*i+1]=150; img[3*i+2]=255; }
                        if sc.theta[i].is_finite() && a.theta[i].is_finite() {
                            let v = (ang(a.theta[i], sc.theta[i]) / 5.0).min(1.0);
                            img[3*i] = (255.0*v) as u8; img[3*i+1] = (255.0*(1.0-v)) as u8; img[3*i+2]=0;
                        }
                    }
                    write_rgb8(&Path::new(&format!("/tmp/err_synth_{kind:?}.png")), size, size, &img).unwrap();
                    let mut e2 = vec![]; let mut hi = vec![];
                    for i in 0..size*size { if sc.theta[i].is_finite() && a.theta[i].is_finite() { let er = ang(a.theta[i], sc.theta[i]); e2.push(er); if a.weight[i] > 0.7 { hi.push(er);} } }
                    let (m2, mn2, _, _, n2) = stats(&mut hi);
                    println!("   weight>0.7: {n2} px median {m2:.3} mean {mn2:.3}");
                }
                let (med, mean, p95, max, n) = stats(&mut e);
                println!("synth {size} {kind:?} {filter:?} gen {tg:.2}s: gt {gtn} both {n} median {med:.3} mean {mean:.3} p95 {p95:.2} max {max:.1}");
            }
        }
    }
}
