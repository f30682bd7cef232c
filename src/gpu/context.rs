//! The wgpu context: adapters, the device and queue, and the compiled pipelines, made once.

use super::GpuError;
use std::sync::Arc;

/// What `gpu-info` reports about one adapter.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AdapterReport {
    /// Position in wgpu's enumeration (over the backends `WGPU_BACKEND` allows).
    pub index: usize,
    pub name: String,
    /// `DiscreteGpu`, `IntegratedGpu`, `VirtualGpu`, `Cpu` or `Other`.
    pub device_type: String,
    /// `Vulkan`, `Metal`, `Dx12`, `Gl`, ...
    pub backend: String,
    pub driver: String,
    pub driver_info: String,
    /// Whether it is a hardware adapter (discrete, integrated or virtual GPU): what `auto` takes.
    pub hardware: bool,
    /// Whether it runs compute shaders at all (downlevel compute support).
    pub compute: bool,
    pub max_storage_buffer_binding_size: u64,
    pub max_buffer_size: u64,
    pub max_compute_workgroups_per_dimension: u32,
    pub max_compute_workgroup_storage_size: u32,
    pub max_compute_invocations_per_workgroup: u32,
    pub max_storage_buffers_per_shader_stage: u32,
}

fn device_type_name(t: wgpu::DeviceType) -> &'static str {
    match t {
        wgpu::DeviceType::DiscreteGpu => "DiscreteGpu",
        wgpu::DeviceType::IntegratedGpu => "IntegratedGpu",
        wgpu::DeviceType::VirtualGpu => "VirtualGpu",
        wgpu::DeviceType::Cpu => "Cpu",
        wgpu::DeviceType::Other => "Other",
    }
}

fn is_hardware(t: wgpu::DeviceType) -> bool {
    matches!(
        t,
        wgpu::DeviceType::DiscreteGpu
            | wgpu::DeviceType::IntegratedGpu
            | wgpu::DeviceType::VirtualGpu
    )
}

fn report(index: usize, a: &wgpu::Adapter) -> AdapterReport {
    let info = a.get_info();
    let l = a.limits();
    let caps = a.get_downlevel_capabilities();
    AdapterReport {
        index,
        name: info.name.clone(),
        device_type: device_type_name(info.device_type).into(),
        backend: format!("{:?}", info.backend),
        driver: info.driver.clone(),
        driver_info: info.driver_info.clone(),
        hardware: is_hardware(info.device_type),
        compute: caps.flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS),
        max_storage_buffer_binding_size: l.max_storage_buffer_binding_size,
        max_buffer_size: l.max_buffer_size,
        max_compute_workgroups_per_dimension: l.max_compute_workgroups_per_dimension,
        max_compute_workgroup_storage_size: l.max_compute_workgroup_storage_size,
        max_compute_invocations_per_workgroup: l.max_compute_invocations_per_workgroup,
        max_storage_buffers_per_shader_stage: l.max_storage_buffers_per_shader_stage,
    }
}

/// The adapters wgpu sees, honouring `WGPU_BACKEND` (which backends to look at; by default
/// Vulkan, Metal and DX12, and GL only where those have no adapter, since GL's compute is the
/// least capable and probing it prints windowing-system noise on headless machines) and
/// `WGPU_ADAPTER_NAME` (a case-insensitive substring of the adapter's name: only matching
/// adapters are candidates). Returns the instance (adapters live no longer than it) and the
/// candidates, in wgpu's order.
fn candidates() -> (wgpu::Instance, Vec<wgpu::Adapter>) {
    let open = |backends: wgpu::Backends| {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = backends;
        let instance = wgpu::Instance::new(desc);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
        if let Ok(want) = std::env::var("WGPU_ADAPTER_NAME") {
            let want = want.to_lowercase();
            adapters.retain(|a| a.get_info().name.to_lowercase().contains(&want));
        }
        (instance, adapters)
    };
    match wgpu::Backends::from_env() {
        Some(backends) => open(backends),
        None => {
            let primary = open(wgpu::Backends::PRIMARY);
            if primary.1.is_empty() {
                open(wgpu::Backends::GL)
            } else {
                primary
            }
        }
    }
}

/// Every adapter wgpu sees (after `WGPU_BACKEND` / `WGPU_ADAPTER_NAME`).
pub fn adapters() -> Vec<AdapterReport> {
    let (_instance, adapters) = candidates();
    adapters
        .iter()
        .enumerate()
        .map(|(i, a)| report(i, a))
        .collect()
}

/// Which adapter a backend choice would take among `reports`: `hardware_only` (the `auto`
/// choice) takes the best hardware adapter (discrete, then integrated, then virtual; Vulkan,
/// Metal or DX12 before GL), otherwise any adapter that computes, software last.
pub fn pick(reports: &[AdapterReport], hardware_only: bool) -> Option<usize> {
    let rank = |r: &AdapterReport| -> Option<(u32, u32)> {
        if !r.compute {
            return None;
        }
        let kind = match r.device_type.as_str() {
            "DiscreteGpu" => 0,
            "IntegratedGpu" => 1,
            "VirtualGpu" => 2,
            _ if hardware_only => return None,
            "Cpu" => 3,
            _ => 4,
        };
        let api = if r.backend == "Gl" { 1 } else { 0 };
        Some((kind, api))
    };
    reports
        .iter()
        .filter_map(|r| rank(r).map(|k| (k, r.index)))
        .min()
        .map(|(_, i)| i)
}

/// The device, queue and compiled pipelines of one adapter, made once and shared (`Arc`) by
/// every evaluator that uses it.
pub struct GpuContext {
    pub(crate) device: wgpu::Device,
    pub(crate) queue: wgpu::Queue,
    pub(crate) report: AdapterReport,
    pub(crate) limits: wgpu::Limits,
    pub(crate) pipelines: super::pipelines::Pipelines,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext")
            .field("adapter", &self.report.name)
            .field("backend", &self.report.backend)
            .finish()
    }
}

impl GpuContext {
    /// A context on the adapter that `pick` chooses (`hardware_only` for `auto`). `Ok(None)`
    /// when there is no such adapter.
    pub fn new(hardware_only: bool) -> Result<Option<Arc<Self>>, GpuError> {
        let (_instance, adapters) = candidates();
        let reports: Vec<_> = adapters
            .iter()
            .enumerate()
            .map(|(i, a)| report(i, a))
            .collect();
        let Some(i) = pick(&reports, hardware_only) else {
            return Ok(None);
        };
        Self::on(&adapters[i], reports[i].clone()).map(|c| Some(Arc::new(c)))
    }

    /// A context on adapter `index` of [`adapters`] (for benchmarking each adapter in turn).
    pub fn with_index(index: usize) -> Result<Arc<Self>, GpuError> {
        let (_instance, adapters) = candidates();
        let a = adapters.get(index).ok_or_else(|| {
            GpuError::Device(format!(
                "adapter {index} does not exist ({} adapters)",
                adapters.len()
            ))
        })?;
        Self::on(a, report(index, a)).map(Arc::new)
    }

    fn on(adapter: &wgpu::Adapter, report: AdapterReport) -> Result<Self, GpuError> {
        // Ask for everything the adapter allows: the batch splitting reads the limits back.
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("beliefsteer"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| GpuError::Device(format!("{}: {e}", report.name)))?;
        let pipelines = super::pipelines::Pipelines::new(&device)?;
        Ok(Self {
            device,
            queue,
            report,
            limits,
            pipelines,
        })
    }

    /// The adapter this context runs on.
    pub fn adapter(&self) -> &AdapterReport {
        &self.report
    }

    /// One line: the adapter's name, type and backend.
    pub fn describe(&self) -> String {
        format!(
            "{} ({}, {})",
            self.report.name, self.report.device_type, self.report.backend
        )
    }
}
