//! Orbit camera around the volume: standard radiological views, framing, mouse and keyboard.

use bevy::camera::ScalingMode;
use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::prelude::*;
use glam::DVec3;
use medxr_volume::lps_direction_to_bevy;

/// The six views a radiologist names, by where the viewer stands relative to the patient.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StandardView {
    Anterior,
    Posterior,
    Left,
    Right,
    Superior,
    Inferior,
}

impl StandardView {
    pub const ALL: [StandardView; 6] = [
        Self::Anterior,
        Self::Posterior,
        Self::Left,
        Self::Right,
        Self::Superior,
        Self::Inferior,
    ];

    /// Viewing direction and screen-up, in patient LPS. Views from the head or the feet keep
    /// anterior at the top, so the inferior view is the radiological axial view.
    pub fn lps_forward_up(self) -> (DVec3, DVec3) {
        let anterior = -DVec3::Y;
        match self {
            Self::Anterior => (DVec3::Y, DVec3::Z),
            Self::Posterior => (-DVec3::Y, DVec3::Z),
            Self::Left => (-DVec3::X, DVec3::Z),
            Self::Right => (DVec3::X, DVec3::Z),
            Self::Superior => (-DVec3::Z, anterior),
            Self::Inferior => (DVec3::Z, anterior),
        }
    }

    /// Camera rotation in the Bevy world for this view.
    pub fn rotation(self) -> Quat {
        let (forward, up) = self.lps_forward_up();
        Transform::IDENTITY
            .looking_to(lps_direction_to_bevy(forward), lps_direction_to_bevy(up))
            .rotation
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Anterior => "anterior",
            Self::Posterior => "posterior",
            Self::Left => "left",
            Self::Right => "right",
            Self::Superior => "superior",
            Self::Inferior => "inferior",
        }
    }

    pub fn key(self) -> KeyCode {
        match self {
            Self::Anterior => KeyCode::KeyA,
            Self::Posterior => KeyCode::KeyP,
            Self::Left => KeyCode::KeyL,
            Self::Right => KeyCode::KeyR,
            Self::Superior => KeyCode::KeyS,
            Self::Inferior => KeyCode::KeyI,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProjectionKind {
    Perspective,
    Ortho,
}

impl ProjectionKind {
    pub const ALL: [ProjectionKind; 2] = [Self::Perspective, Self::Ortho];

    pub fn name(self) -> &'static str {
        match self {
            Self::Perspective => "perspective",
            Self::Ortho => "ortho",
        }
    }
}

/// Vertical field of view of the perspective camera.
pub const FOV_Y: f32 = std::f32::consts::FRAC_PI_4;

/// A camera orbiting `focus`; its transform and projection are derived from these fields.
#[derive(Component, Clone, Debug)]
pub struct OrbitCamera {
    pub focus: Vec3,
    pub rotation: Quat,
    /// Radius (m) of the sphere that must fit in view at zoom 1.
    pub scene_radius: f32,
    pub zoom: f32,
    pub projection: ProjectionKind,
}

impl OrbitCamera {
    pub fn new(
        focus: Vec3,
        scene_radius: f32,
        view: StandardView,
        projection: ProjectionKind,
    ) -> Self {
        Self {
            focus,
            rotation: view.rotation(),
            scene_radius,
            zoom: 1.0,
            projection,
        }
    }

    /// Distance from the focus at which a perspective camera with aspect `aspect` (width/height)
    /// shows the whole scene sphere.
    pub fn framing_distance(&self, aspect: f32) -> f32 {
        let half_fov_y = FOV_Y * 0.5;
        let half_fov_x = (half_fov_y.tan() * aspect).atan();
        self.scene_radius / half_fov_y.min(half_fov_x).sin()
    }

    pub fn transform(&self, aspect: f32) -> Transform {
        let distance = match self.projection {
            ProjectionKind::Perspective => self.framing_distance(aspect) / self.zoom,
            // Far enough that the whole scene is in front of the near plane.
            ProjectionKind::Ortho => 3.0 * self.scene_radius,
        };
        Transform {
            translation: self.focus + self.rotation * Vec3::Z * distance,
            rotation: self.rotation,
            ..default()
        }
    }

    pub fn projection_component(&self) -> Projection {
        match self.projection {
            ProjectionKind::Perspective => Projection::Perspective(PerspectiveProjection {
                fov: FOV_Y,
                near: self.scene_radius * 0.01,
                far: self.scene_radius * 100.0,
                ..default()
            }),
            ProjectionKind::Ortho => Projection::Orthographic(OrthographicProjection {
                scaling_mode: ScalingMode::AutoMin {
                    min_width: 2.0 * self.scene_radius,
                    min_height: 2.0 * self.scene_radius,
                },
                scale: 1.0 / self.zoom,
                near: 0.0,
                far: 6.0 * self.scene_radius,
                ..OrthographicProjection::default_3d()
            }),
        }
    }

    pub fn set_view(&mut self, view: StandardView) {
        self.rotation = view.rotation();
    }
}

/// Keep each orbit camera's transform and projection in step with its fields.
pub fn apply_orbit(
    mut cameras: Query<
        (&OrbitCamera, &Camera, &mut Transform, &mut Projection),
        Or<(Changed<OrbitCamera>, Changed<Camera>)>,
    >,
) {
    for (orbit, camera, mut transform, mut projection) in &mut cameras {
        let aspect = camera
            .logical_viewport_size()
            .map_or(1.0, |s| s.x / s.y.max(1.0));
        *transform = orbit.transform(aspect);
        *projection = orbit.projection_component();
    }
}

/// Radians of rotation per pixel of mouse drag.
const ROTATE_SPEED: f32 = 0.008;
const ZOOM_PER_WHEEL_LINE: f32 = 1.1;

/// Left drag rotates, right or middle drag pans, the wheel zooms, while the pointer is over the
/// camera's part of the window (the panels around it are egui's). Ctrl + left drag is the
/// segmentation brush's, not a rotation.
pub fn mouse_orbit(
    buttons: Res<ButtonInput<MouseButton>>,
    keys: Res<ButtonInput<KeyCode>>,
    motion: Res<AccumulatedMouseMotion>,
    scroll: Res<AccumulatedMouseScroll>,
    window: Single<&Window, With<bevy::window::PrimaryWindow>>,
    mut cameras: Query<(&mut OrbitCamera, &Camera)>,
) {
    let Some(cursor) = window.cursor_position() else {
        return;
    };
    for (mut orbit, camera) in &mut cameras {
        if !camera
            .logical_viewport_rect()
            .is_some_and(|r| r.contains(cursor))
        {
            continue;
        }
        let delta = motion.delta;
        // Ctrl+drag paints and Shift+click picks (the tools), so neither turns the view.
        let tool_key = keys.any_pressed([
            KeyCode::ControlLeft,
            KeyCode::ControlRight,
            KeyCode::ShiftLeft,
            KeyCode::ShiftRight,
        ]);
        if buttons.pressed(MouseButton::Left) && !tool_key && delta != Vec2::ZERO {
            let yaw = Quat::from_rotation_y(-delta.x * ROTATE_SPEED);
            let pitch = Quat::from_rotation_x(-delta.y * ROTATE_SPEED);
            orbit.rotation = (yaw * orbit.rotation * pitch).normalize();
        }
        if (buttons.pressed(MouseButton::Right) || buttons.pressed(MouseButton::Middle))
            && !tool_key
            && delta != Vec2::ZERO
        {
            let height_px = camera.logical_viewport_size().map_or(1.0, |s| s.y.max(1.0));
            let metres_per_px = 2.0 * orbit.scene_radius / orbit.zoom / height_px;
            let (right, up) = (orbit.rotation * Vec3::X, orbit.rotation * Vec3::Y);
            orbit.focus += (-right * delta.x + up * delta.y) * metres_per_px;
        }
        if scroll.delta.y != 0.0 {
            orbit.zoom = (orbit.zoom * ZOOM_PER_WHEEL_LINE.powf(scroll.delta.y)).clamp(0.1, 50.0);
        }
    }
}

/// Whether Ctrl is down for this frame's keys: held, or pressed or released during the frame (a
/// quick Ctrl+O can press and release both keys between two frames).
pub fn ctrl_held(keys: &ButtonInput<KeyCode>) -> bool {
    let ctrl = [KeyCode::ControlLeft, KeyCode::ControlRight];
    keys.any_pressed(ctrl) || keys.any_just_pressed(ctrl) || keys.any_just_released(ctrl)
}

/// A/P/L/R/S/I jump to the standard views, F reframes, O switches perspective/orthographic
/// (with Ctrl held the letters are the menus' shortcuts, not views).
pub fn keyboard_views(
    keys: Res<ButtonInput<KeyCode>>,
    mut cameras: Query<&mut OrbitCamera>,
    home: Res<HomeFocus>,
) {
    if ctrl_held(&keys) {
        return;
    }
    for mut orbit in &mut cameras {
        for view in StandardView::ALL {
            if keys.just_pressed(view.key()) {
                orbit.set_view(view);
            }
        }
        if keys.just_pressed(KeyCode::KeyF) {
            orbit.focus = home.0;
            orbit.zoom = 1.0;
        }
        if keys.just_pressed(KeyCode::KeyO) {
            orbit.projection = match orbit.projection {
                ProjectionKind::Perspective => ProjectionKind::Ortho,
                ProjectionKind::Ortho => ProjectionKind::Perspective,
            };
        }
    }
}

/// Where F brings the camera focus back to: the centre of the volume.
#[derive(Resource, Clone, Copy, Debug)]
pub struct HomeFocus(pub Vec3);

/// The ray under `pointer` (a window point) through `camera`'s viewport in the volume's frame,
/// LPS mm (origin, direction, the direction not normalised); None outside the viewport.
pub fn pointer_ray_lps(
    camera: &Camera,
    camera_transform: &GlobalTransform,
    volume: &GlobalTransform,
    pointer: Vec2,
) -> Option<(glam::DVec3, glam::DVec3)> {
    if !camera
        .logical_viewport_rect()
        .is_some_and(|r| r.contains(pointer))
    {
        return None;
    }
    let ray = camera.viewport_to_world(camera_transform, pointer).ok()?;
    // Into the volume's frame, then from Bevy metres to LPS millimetres.
    let to_local = volume.affine().inverse();
    Some((
        medxr_volume::bevy_to_lps(to_local.transform_point3(ray.origin)),
        medxr_volume::bevy_to_lps(to_local.transform_vector3(*ray.direction)),
    ))
}
