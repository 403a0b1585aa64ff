//! Choosing the graphics backend and finding out, before Bevy starts, whether an adapter exists.

use bevy::render::RenderPlugin;
use bevy::render::settings::{Backends, RenderCreation, WgpuSettings};

/// Backends medxr renders with: `WGPU_BACKEND` when set, otherwise Vulkan/Metal/DX12. GL is left
/// out on purpose: where Vulkan is missing, Bevy's GL fallback renders nothing headless, which
/// would be a silently blank image instead of a clear error.
pub fn backends() -> Backends {
    Backends::from_env().unwrap_or(Backends::PRIMARY)
}

/// Name and kind of the adapter Bevy will get, or why there is none.
pub fn probe_adapter() -> Result<String, String> {
    let backends = backends();
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends,
        ..wgpu::InstanceDescriptor::new_without_display_handle_from_env()
    });
    let adapter = bevy::tasks::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default()))
        .map_err(|_| {
            format!(
                "no graphics adapter found for backends {backends:?}; install a Vulkan driver \
                 (on Debian: apt-get install mesa-vulkan-drivers libvulkan1 for the CPU renderer lavapipe)"
            )
        })?;
    let info = adapter.get_info();
    let driver = format!("{} {}", info.driver, info.driver_info);
    Ok(match driver.trim() {
        "" => format!("{} ({:?}, {:?})", info.name, info.device_type, info.backend),
        driver => format!(
            "{} ({:?}, {:?}, driver {driver})",
            info.name, info.device_type, info.backend
        ),
    })
}

pub fn render_plugin(synchronous_pipeline_compilation: bool) -> RenderPlugin {
    RenderPlugin {
        render_creation: RenderCreation::Automatic(Box::new(WgpuSettings {
            backends: Some(backends()),
            ..Default::default()
        })),
        synchronous_pipeline_compilation,
        ..Default::default()
    }
}
