//! Bevy adapter: each slicing plane is a child entity of a [`PatientVolume`] showing the
//! resliced image as a textured quad, outlined in the plane's colour.

use crate::isodose;
use crate::overlay::{OverlayKind, blend_overlay, reslice_overlay};
use crate::reslice::{
    Orientation, SlabMode, SliceImage, SlicePlane, WindowLevel, cut_away, native_pixel_size,
    position_range, reslice_slab, to_rgba8,
};
use bevy::asset::RenderAssetUsages;
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
use glam::{DMat3, DQuat, DVec3};
use medxr_volume::lps_to_bevy;
use medxr_volume::plugin::{CutAway, PatientVolume, VolumeAsset};

/// A standard slicing plane of its parent volume, at `position_mm` along the plane normal (LPS).
#[derive(Component, Clone, Debug, PartialEq)]
#[require(Transform, Visibility)]
pub struct SliceView {
    pub orientation: Orientation,
    pub position_mm: f64,
    /// Thickness (mm) of the slab projected onto the plane; 0 shows the plane alone.
    pub slab_mm: f64,
    pub slab_mode: SlabMode,
    /// Cut the 3D rendering at this plane, keeping the side the normal points to (`Some(true)`)
    /// or the other side (`Some(false)`).
    pub clip: Option<bool>,
    /// Tilt (degrees) of an oblique plane away from its standard orientation: about the image's
    /// column direction, then about its row direction. Zero for the standard plane.
    pub tilt_deg: [f64; 2],
    /// Align the plane to these volume axes (the columns of a direction matrix) instead of the
    /// patient's: on an oblique scan, the plane through its own voxel rows.
    pub volume_axes: Option<DMat3>,
}

impl SliceView {
    pub fn new(orientation: Orientation, position_mm: f64) -> Self {
        Self {
            orientation,
            position_mm,
            slab_mm: 0.0,
            slab_mode: SlabMode::Mip,
            clip: None,
            tilt_deg: [0.0; 2],
            volume_axes: None,
        }
    }

    /// Image column and row directions and the normal (LPS), tilted from the standard frame (or
    /// from the volume axes nearest it).
    pub fn axes(&self) -> (DVec3, DVec3, DVec3) {
        let (u, v) = self.orientation.image_axes();
        let n = self.orientation.normal();
        let snap = |d: DVec3| match self.volume_axes {
            Some(axes) => {
                let column = (0..3)
                    .map(|c| axes.col(c))
                    .max_by(|a, b| a.dot(d).abs().total_cmp(&b.dot(d).abs()))
                    .expect("3 axes");
                column * column.dot(d).signum()
            }
            None => d,
        };
        let (u, v, n) = (snap(u), snap(v), snap(n));
        let tilt = DQuat::from_axis_angle(u, self.tilt_deg[0].to_radians())
            * DQuat::from_axis_angle(v, self.tilt_deg[1].to_radians());
        (tilt * u, tilt * v, tilt * n)
    }

    pub fn normal(&self) -> DVec3 {
        self.axes().2
    }

    /// Tilts the plane so its normal is `normal` and moves it through `point` (LPS), as a hand
    /// holding the plane turns and carries it.
    pub fn orient_through(&mut self, normal: DVec3, point: DVec3) {
        let (u, v, n) = Self {
            tilt_deg: [0.0; 2],
            ..self.clone()
        }
        .axes();
        self.tilt_deg = crate::reslice::tilts_towards(u, v, n, normal);
        self.position_mm = self.normal().dot(point);
    }

    /// The plane this view shows on `geometry`, spanning the volume. Untilted, its axes are the
    /// standard ones exactly (pixel centres on voxel centres for an axis-aligned grid).
    pub fn plane(&self, geometry: &medxr_volume::Geometry) -> SlicePlane {
        let (u, v, n) = self.axes();
        SlicePlane::spanning(geometry, u, v, n, self.position_mm)
    }

    /// The kept half-space of a clipping plane: unit normal (LPS) and offset (mm) with
    /// `dot(normal, x) >= offset` kept.
    pub fn clip_half_space(&self) -> Option<(DVec3, f64)> {
        let sign = if self.clip? { 1.0 } else { -1.0 };
        Some((self.normal() * sign, self.position_mm * sign))
    }
}

/// A label map or dose volume drawn over every slice at `opacity`, a dose with isodose lines at
/// `isodose_gy`.
#[derive(Resource, Clone)]
pub struct SliceOverlay {
    pub volume: std::sync::Arc<medxr_volume::Volume>,
    pub kind: OverlayKind,
    pub opacity: f32,
    pub isodose_gy: Vec<f64>,
}

/// The 3D cursor: the LPS point the crosshair of the 2D views marks, drawn in the scene.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct SliceCursor(pub Option<DVec3>);

/// Half-length (mm) of each arm of the 3D cursor.
pub const CURSOR_ARM_MM: f64 = 15.0;

/// Window/level applied to every slice image.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct SliceWindow(pub WindowLevel);

impl Default for SliceWindow {
    fn default() -> Self {
        Self(WindowLevel::PRESETS[0].1)
    }
}

/// What a slice currently shows: the sampled values (kept so a window change needs no resample)
/// and the assets drawing them.
#[derive(Component)]
pub struct SliceRender {
    pub image: SliceImage,
    /// The overlay's values on the same pixels, when an overlay is shown.
    overlay: Option<SliceImage>,
    texture: Handle<Image>,
    material: Handle<StandardMaterial>,
    inverted: bool,
}

impl SliceRender {
    /// The windowed image, for showing the plane in 2D as well.
    pub fn texture(&self) -> &Handle<Image> {
        &self.texture
    }
}

/// Outline colours as 3D Slicer uses them, so its users recognise the planes.
pub fn outline_color(orientation: Orientation) -> Color {
    match orientation {
        Orientation::Axial => Color::srgb(0.95, 0.33, 0.33),
        Orientation::Coronal => Color::srgb(0.43, 0.69, 0.38),
        Orientation::Sagittal => Color::srgb(0.93, 0.84, 0.31),
    }
}

pub struct SlicingPlugin;

impl Plugin for SlicingPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<SliceWindow>()
            .init_resource::<SliceCursor>()
            .init_resource::<CutAway>()
            .add_systems(
                Update,
                (
                    spawn_standard_slices,
                    update_slices,
                    apply_window,
                    draw_outlines,
                    draw_cursor,
                )
                    .chain(),
            );
    }
}

/// Give every new volume its axial, coronal and sagittal planes through its centre.
fn spawn_standard_slices(
    mut commands: Commands,
    volumes: Query<(Entity, &PatientVolume), Without<Children>>,
    assets: Res<Assets<VolumeAsset>>,
) {
    for (entity, handle) in &volumes {
        let Some(VolumeAsset(volume)) = assets.get(&handle.0) else {
            continue;
        };
        for orientation in Orientation::ALL {
            let (lo, hi) = position_range(&volume.geometry, orientation);
            commands.spawn((
                SliceView::new(orientation, (lo + hi) * 0.5),
                Name::new(format!("{} slice", orientation.name())),
                ChildOf(entity),
            ));
        }
    }
}

fn slice_texture(
    image: &SliceImage,
    window: WindowLevel,
    inverted: bool,
    overlay: Option<(&SliceImage, &SliceOverlay)>,
) -> Image {
    let mut rgba = to_rgba8(image, window, inverted);
    if let Some((values, o)) = overlay {
        blend_overlay(&mut rgba, values, &o.kind, o.opacity);
        if matches!(o.kind, OverlayKind::Dose { .. }) && !o.isodose_gy.is_empty() {
            isodose::draw_levels(&mut rgba, values, &o.kind, &o.isodose_gy);
        }
    }
    Image::new(
        Extent3d {
            width: image.width as u32,
            height: image.height as u32,
            depth_or_array_layers: 1,
        },
        TextureDimension::D2,
        rgba,
        // sRGB storage: the grey byte written is the grey byte displayed on an sRGB target.
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::default(),
    )
}

/// Quad through the plane's corners in the volume's local (Bevy) frame, UV (0,0) at the image's
/// top-left.
fn slice_mesh(plane: &SlicePlane) -> Mesh {
    let positions: Vec<[f32; 3]> = plane
        .corners()
        .iter()
        .map(|&c| lps_to_bevy(c).to_array())
        .collect();
    let normal = medxr_volume::lps_direction_to_bevy(plane.normal()).to_array();
    Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, positions)
    .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, vec![normal; 4])
    .with_inserted_attribute(
        Mesh::ATTRIBUTE_UV_0,
        vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
    )
    .with_inserted_indices(Indices::U32(vec![0, 1, 2, 0, 2, 3]))
}

/// Reslice planes that are new or have moved, and all of them when the cut changes (shown
/// empty).
#[allow(clippy::too_many_arguments)]
fn update_slices(
    mut commands: Commands,
    views: Query<(Entity, Ref<SliceView>, &ChildOf, Option<&SliceRender>)>,
    cut: Res<CutAway>,
    volumes: Query<&PatientVolume>,
    assets: Res<Assets<VolumeAsset>>,
    window: Res<SliceWindow>,
    overlay: Option<Res<SliceOverlay>>,
    mut images: ResMut<Assets<Image>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut meshes: ResMut<Assets<Mesh>>,
) {
    let recut = cut.is_changed() && !cut.is_added();
    for (entity, view, parent, render) in &views {
        if !(view.is_changed() || recut) {
            continue;
        }
        let Ok(handle) = volumes.get(parent.parent()) else {
            continue;
        };
        let Some(VolumeAsset(volume)) = assets.get(&handle.0) else {
            continue;
        };
        let plane = view.plane(&volume.geometry);
        let pixel = native_pixel_size(&volume.geometry, plane.u, plane.v);
        let mut image = reslice_slab(volume, &plane, pixel, view.slab_mm, view.slab_mode);
        if let Some(removed) = cut.0.as_deref() {
            cut_away(&mut image, &volume.geometry, removed);
        }
        let mesh = meshes.add(slice_mesh(&image.plane));
        // A new texture each time: a material only picks up a texture it has not seen prepared.
        let overlay_values = overlay
            .as_deref()
            .map(|o| reslice_overlay(&o.volume, &o.kind, &image));
        let shown_overlay = overlay_values.as_ref().zip(overlay.as_deref());
        let texture = images.add(slice_texture(
            &image,
            window.0,
            volume.inverted_display,
            shown_overlay,
        ));
        let material = match render {
            Some(render) => {
                if let Some(mut m) = materials.get_mut(&render.material) {
                    m.base_color_texture = Some(texture.clone());
                }
                render.material.clone()
            }
            None => materials.add(StandardMaterial {
                base_color_texture: Some(texture.clone()),
                unlit: true,
                double_sided: true,
                cull_mode: None,
                // Outside the volume the texture is transparent: cut it out, keep the rest opaque.
                alpha_mode: AlphaMode::Mask(0.5),
                ..default()
            }),
        };
        commands.entity(entity).insert((
            Mesh3d(mesh),
            MeshMaterial3d(material.clone()),
            SliceRender {
                image,
                overlay: overlay_values,
                texture,
                material,
                inverted: volume.inverted_display,
            },
        ));
    }
}

/// Re-window every slice image when the window/level changes.
fn apply_window(
    window: Res<SliceWindow>,
    overlay: Option<Res<SliceOverlay>>,
    mut renders: Query<&mut SliceRender>,
    mut images: ResMut<Assets<Image>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let overlay_changed = overlay.as_ref().is_some_and(|o| o.is_changed());
    if !overlay_changed && (!window.is_changed() || window.is_added()) {
        return;
    }
    for mut render in &mut renders {
        // A changed overlay (an edited label map) is sampled again on the same pixels.
        if let Some(o) = overlay
            .as_deref()
            .filter(|_| overlay_changed || render.overlay.is_none())
        {
            render.overlay = Some(reslice_overlay(&o.volume, &o.kind, &render.image));
        }
        let overlay = render.overlay.as_ref().zip(overlay.as_deref());
        let texture = images.add(slice_texture(
            &render.image,
            window.0,
            render.inverted,
            overlay,
        ));
        if let Some(mut material) = materials.get_mut(&render.material) {
            material.base_color_texture = Some(texture.clone());
        }
        render.texture = texture;
    }
}

/// Three arms along L, P and S through the cursor, each in the colour of the plane it is normal to.
fn draw_cursor(
    mut gizmos: Gizmos,
    cursor: Res<SliceCursor>,
    volumes: Query<&GlobalTransform, With<PatientVolume>>,
) {
    let Some(point) = cursor.0 else { return };
    for transform in &volumes {
        for orientation in Orientation::ALL {
            let arm = orientation.normal() * CURSOR_ARM_MM;
            let [a, b] =
                [point - arm, point + arm].map(|p| transform.transform_point(lps_to_bevy(p)));
            gizmos.line(a, b, outline_color(orientation));
        }
    }
}

fn draw_outlines(
    mut gizmos: Gizmos,
    slices: Query<(
        &SliceView,
        &SliceRender,
        &GlobalTransform,
        &InheritedVisibility,
    )>,
) {
    for (view, render, transform, visibility) in &slices {
        if !visibility.get() {
            continue;
        }
        let corners = render
            .image
            .plane
            .corners()
            .map(|c| transform.transform_point(lps_to_bevy(c)));
        gizmos.linestrip(
            corners.iter().copied().chain([corners[0]]),
            outline_color(view.orientation),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cutting_plane_keeps_the_side_it_names() {
        let mut axial = SliceView::new(Orientation::Axial, 30.0);
        assert_eq!(axial.clip_half_space(), None);
        // Keep superior of S = 30 mm: dot(S, x) >= 30.
        axial.clip = Some(true);
        assert_eq!(axial.clip_half_space(), Some((DVec3::Z, 30.0)));
        // Keep inferior: dot(-S, x) >= -30, i.e. S <= 30 mm.
        axial.clip = Some(false);
        assert_eq!(axial.clip_half_space(), Some((-DVec3::Z, -30.0)));
        // Coronal planes' normal points posterior.
        let coronal = SliceView {
            clip: Some(true),
            ..SliceView::new(Orientation::Coronal, -12.5)
        };
        assert_eq!(coronal.clip_half_space(), Some((DVec3::Y, -12.5)));
    }
}

#[cfg(test)]
mod oblique_tests {
    use super::*;
    use medxr_volume::Geometry;

    #[test]
    fn a_plane_aligned_to_the_volume_axes_follows_an_oblique_scan() {
        // A scan rotated 20 degrees about S: its rows and columns are not the patient's L and P.
        let r = DMat3::from_rotation_z(20f64.to_radians());
        let mut view = SliceView::new(Orientation::Coronal, 0.0);
        view.volume_axes = Some(r);
        let (u, v, n) = view.axes();
        assert!((n - r.col(1)).length() < 1e-12, "normal {n}");
        assert!(
            (u - r.col(0)).length() < 1e-12 && (v + DVec3::Z).length() < 1e-12,
            "{u} {v}"
        );
    }

    #[test]
    fn a_tilted_plane_turns_its_normal_and_stays_through_its_position() {
        let mut view = SliceView::new(Orientation::Axial, 20.0);
        view.tilt_deg = [30.0, 0.0];
        let (u, v, n) = view.axes();
        // Axial columns run to the patient's left: tilting about them keeps them and turns the
        // normal 30 degrees away from S.
        assert!((u - DVec3::X).length() < 1e-12);
        assert!((n.dot(DVec3::Z) - 30f64.to_radians().cos()).abs() < 1e-12);
        assert!(u.dot(v).abs() < 1e-12 && n.dot(u).abs() < 1e-12 && n.dot(v).abs() < 1e-12);
        let g = Geometry::axis_aligned([40, 40, 40], DVec3::ONE, DVec3::splat(-19.5)).unwrap();
        let plane = view.plane(&g);
        assert!((plane.center.dot(n) - 20.0).abs() < 1e-9);
        assert!((plane.normal() - n).length() < 1e-12 || (plane.normal() + n).length() < 1e-12);
    }
}

#[cfg(test)]
mod standard_plane_tests {
    use super::*;
    use medxr_volume::Geometry;

    #[test]
    fn an_untilted_view_shows_exactly_the_standard_plane() {
        let g = Geometry::axis_aligned(
            [30, 20, 10],
            DVec3::new(0.7, 0.8, 2.5),
            DVec3::new(-10.0, 4.0, 7.0),
        )
        .unwrap();
        for orientation in Orientation::ALL {
            let view = SliceView::new(orientation, 3.25);
            assert_eq!(
                view.plane(&g),
                SlicePlane::standard(&g, orientation, 3.25),
                "{orientation:?}"
            );
        }
    }
}
