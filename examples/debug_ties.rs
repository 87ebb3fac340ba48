use skinage::*;
fn main() {
    let scene = scene::Scene::load(std::path::Path::new("pipelines/default.toml")).unwrap();
    let p = pipeline::run_products(&scene).unwrap();
    let a = p.anatomy.unwrap();
    for name in ["orbicularis_oculi_right", "orbicularis_oculi_left", "levator_labii_superioris_right", "levator_labii_superioris_left"] {
        let m = a.muscles.iter().find(|m| m.name == name).unwrap();
        print!("{name}: ");
        for i in [0, 2, 4, 6] { let k = &m.key_points[i.min(m.key_points.len()-1)][m.key_points[0].len()-1]; print!("uv({:.3},{:.3}) x{:+.1} y{:+.1} z{:+.1} | ", k.face_uv.x, k.face_uv.y, k.position_m.x*1e3, k.position_m.y*1e3, k.position_m.z*1e3); }
        println!();
    }
}
