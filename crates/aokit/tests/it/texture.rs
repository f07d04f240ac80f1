//! Texel layouts of a real UV-mapped mesh: every sample point maps back to its texel.

use aokit::mesh::io::load;
use aokit::texture::TexelLayout;
use glam::Vec2;
use std::path::Path;

#[test]
fn spot_texels_map_back_to_their_surface_points() {
    let mesh = load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/spot.obj"))
        .unwrap()
        .world_mesh();
    let uvs = mesh.corner_uvs.as_ref().expect("spot has UVs");
    let size = 256u32;
    let layout = TexelLayout::new(&mesh, size, 1).unwrap();
    assert_eq!(layout.degenerate_uv_triangles, 0);
    let (mut inside, mut outside) = (0, 0);
    for (smp, pos) in layout.samples.iter().zip(&layout.positions) {
        let (x, y) = (smp.texel % size, smp.texel / size);
        let centre = Vec2::new(x as f32 + 0.5, y as f32 + 0.5) / size as f32;
        let [a, b, c] = uvs[smp.triangle as usize];
        let [wa, wb, wc] = smp.bary;
        let uv = a * wa + b * wb + c * wc;
        // The point is on its triangle, in UV and in space.
        assert!(smp.bary.iter().all(|&w| w >= -1e-5), "{:?}", smp.bary);
        let [ia, ib, ic] =
            mesh.triangles[smp.triangle as usize].map(|i| mesh.positions[i as usize]);
        assert!((ia * wa + ib * wb + ic * wc - *pos).length() < 1e-5);
        let d = (uv - centre).length() * size as f32;
        if d < 1e-3 {
            inside += 1;
        } else {
            // Conservative coverage: the closest point of a triangle overlapping the texel.
            assert!(
                d <= std::f32::consts::SQRT_2 * 0.5 + 1e-3,
                "texel {x},{y}: {d} texels away"
            );
            outside += 1;
        }
    }
    assert!(
        inside > 10 * outside,
        "{inside} centres inside, {outside} clamped"
    );
    assert!(outside > 0, "conservative coverage should add edge texels");
}
