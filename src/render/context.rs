//! The wgpu instance, adapter, device and queue, headless or for a window.
//!
//! Any adapter will do: a GPU when there is one, else a CPU implementation
//! (Mesa's lavapipe for Vulkan, llvmpipe for GL), which is how the tests run
//! on machines without a GPU. `WGPU_BACKEND` (e.g. `vulkan`, `gl`) restricts
//! the backends, `WGPU_ADAPTER_NAME` picks an adapter by (part of) its name and
//! `WGPU_POWER_PREF` (`low`/`high`) the preference, as in wgpu's examples.
//!
//! The device is requested with the adapter's own limits rather than the
//! WebGPU defaults: lavapipe binds at most 128 MiB of storage buffer and a
//! GPU much more, and the renderer sizes its buffers from these limits.
//! `TIMESTAMP_QUERY` is requested when the adapter has it, for GPU timings.

use super::RenderError;

/// A wgpu device and what it was made from.
pub struct RenderContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: wgpu::Adapter,
    pub info: wgpu::AdapterInfo,
    /// Whether the device has `Features::TIMESTAMP_QUERY` (GPU timings).
    pub timestamps: bool,
}

impl RenderContext {
    /// Headless: any adapter (GPU or CPU fallback). Vulkan, Metal and DX12 are
    /// tried first, GL only if they have no adapter: probing GL through EGL
    /// costs time and prints Mesa warnings on machines without a desktop session.
    pub fn headless() -> Result<RenderContext, RenderError> {
        if std::env::var_os("WGPU_BACKEND").is_none() {
            let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
            desc.backends = wgpu::Backends::PRIMARY;
            let primary = wgpu::Instance::new(desc);
            if let Ok(adapter) = pollster::block_on(pick_adapter(&primary, None)) {
                return pollster::block_on(Self::from_adapter(adapter));
            }
        }
        let instance = Self::new_instance();
        pollster::block_on(async {
            let adapter = pick_adapter(&instance, None).await?;
            Self::from_adapter(adapter).await
        })
    }

    /// For a window: an adapter compatible with `surface` (the viewer calls this).
    pub fn for_surface(instance: &wgpu::Instance, surface: &wgpu::Surface<'_>) -> Result<RenderContext, RenderError> {
        pollster::block_on(async {
            let adapter = pick_adapter(instance, Some(surface)).await?;
            Self::from_adapter(adapter).await
        })
    }

    /// An instance with every backend this build has, filtered by `WGPU_BACKEND`.
    ///
    /// Without a display handle: enough headless and for Vulkan windows. On
    /// GL under Wayland, build the instance yourself with
    /// `InstanceDescriptor::new_with_display_handle(...)` and call
    /// [`RenderContext::for_surface`] with it.
    pub fn new_instance() -> wgpu::Instance {
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
    }

    /// "name (backend, device type)", for logs and benchmark rows.
    pub fn describe(&self) -> String {
        format!("{} ({:?}, {:?})", self.info.name, self.info.backend, self.info.device_type)
    }

    async fn from_adapter(adapter: wgpu::Adapter) -> Result<RenderContext, RenderError> {
        let info = adapter.get_info();
        let required_features = adapter.features() & wgpu::Features::TIMESTAMP_QUERY;
        let descriptor = wgpu::DeviceDescriptor {
            label: Some("pointao device"),
            required_features,
            required_limits: adapter.limits(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        };
        let (device, queue) = adapter
            .request_device(&descriptor)
            .await
            .map_err(|source| RenderError::RequestDevice { adapter: info.name.clone(), source })?;
        Ok(RenderContext {
            device,
            queue,
            adapter,
            timestamps: required_features.contains(wgpu::Features::TIMESTAMP_QUERY),
            info,
        })
    }
}

/// `WGPU_ADAPTER_NAME` when set, else wgpu's choice, else a fallback (CPU) adapter.
async fn pick_adapter(
    instance: &wgpu::Instance,
    surface: Option<&wgpu::Surface<'_>>,
) -> Result<wgpu::Adapter, RenderError> {
    if let Ok(wanted) = std::env::var("WGPU_ADAPTER_NAME") {
        let adapters = instance.enumerate_adapters(wgpu::Backends::all()).await;
        let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
        return adapters
            .into_iter()
            .filter(|a| surface.is_none_or(|s| a.is_surface_supported(s)))
            .find(|a| a.get_info().name.to_lowercase().contains(&wanted.to_lowercase()))
            .ok_or_else(|| RenderError::NoAdapter {
                detail: format!(" matching WGPU_ADAPTER_NAME={wanted:?} (adapters: {names:?})"),
            });
    }
    let mut options = wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::from_env().unwrap_or(wgpu::PowerPreference::HighPerformance),
        force_fallback_adapter: false,
        compatible_surface: surface,
        apply_limit_buckets: false,
    };
    match instance.request_adapter(&options).await {
        Ok(adapter) => Ok(adapter),
        Err(first) => {
            options.force_fallback_adapter = true;
            instance
                .request_adapter(&options)
                .await
                .map_err(|_| RenderError::NoAdapter { detail: format!(" ({first})") })
        }
    }
}
