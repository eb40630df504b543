use mstz::atomistic::LennardJones;
use mstz::atomistic::md::Md;
use mstz::rs_cell::quench::random_glass_start;
use rand::SeedableRng;
fn main() {
    let pot = LennardJones::kob_andersen_smooth();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let t = std::time::Instant::now();
    let sys = random_glass_start(&pot, 250, 1.2, &mut rng).unwrap();
    println!("start {:?}", t.elapsed());
    let mut md = Md::new(&pot, sys, 0.002, 0.3);
    md.friction = Some(1.0);
    md.thermalise(1.0, &mut rng);
    let t = std::time::Instant::now();
    for _ in 0..10000 {
        md.step(&pot, 1.0, &mut rng);
    }
    println!(
        "10k steps {:?}, builds {}, T {}",
        t.elapsed(),
        md.workspace.list.builds(),
        md.temperature()
    );
    let mut tsum = 0.0;
    for k in 0..20000 {
        let temp = 1.0 - 0.98 * k as f64 / 20000.0;
        md.step(&pot, temp, &mut rng);
        if k >= 19000 {
            tsum += md.temperature();
        }
    }
    println!("quenched, mean T last 1000 steps {}", tsum / 1000.0);
    let mut sys = md.system.clone();
    let t = std::time::Instant::now();
    let rep = mstz::rs_cell::quench::relax_to_zero_stress(&pot, &mut sys, 1e-10, 1e-8);
    println!("zero stress {:?}: {:?}", t.elapsed(), rep);
}
#[allow(dead_code)]
fn unused() {}
