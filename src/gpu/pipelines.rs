//! The compute pipelines and their bind-group layouts, compiled once per device (held by the
//! [`GpuContext`](super::GpuContext), used by the evaluator's dispatches).

use super::{GpuError, shaders};

/// The compiled pipelines and their layouts.
pub struct Pipelines {
    pub(super) eval0: wgpu::BindGroupLayout,
    pub(super) eval1: wgpu::BindGroupLayout,
    pub(super) cvar: wgpu::ComputePipeline,
    pub(super) entropy: wgpu::ComputePipeline,
    pub(super) draws_layout: wgpu::BindGroupLayout,
    pub(super) draws: wgpu::ComputePipeline,
}

fn storage(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn uniform(binding: u32, dynamic: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: dynamic,
            min_binding_size: None,
        },
        count: None,
    }
}

impl Pipelines {
    pub(crate) fn new(device: &wgpu::Device) -> Result<Self, GpuError> {
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let compile = |m: &shaders::ShaderModule| {
            device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(m.name),
                source: wgpu::ShaderSource::Wgsl(m.source.as_str().into()),
            })
        };
        let eval_module = compile(&shaders::evaluator_module());
        let draws_module = compile(&shaders::draws_module());
        let eval0 = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("evaluator group 0"),
            entries: &[
                uniform(0, false),
                storage(1, true),
                storage(2, true),
                storage(3, true),
                storage(4, true),
                storage(5, true),
                storage(6, false),
                storage(7, false),
            ],
        });
        let eval1 = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("evaluator group 1"),
            entries: &[uniform(0, true)],
        });
        let eval_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("evaluator"),
            bind_group_layouts: &[Some(&eval0), Some(&eval1)],
            immediate_size: 0,
        });
        let pipeline = |layout: &wgpu::PipelineLayout, module: &wgpu::ShaderModule, ep: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(ep),
                layout: Some(layout),
                module,
                entry_point: Some(ep),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                cache: None,
            })
        };
        let cvar = pipeline(&eval_layout, &eval_module, "cvar_main");
        let entropy = pipeline(&eval_layout, &eval_module, "entropy_main");
        let draws_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("draws"),
            entries: &[
                uniform(0, false),
                storage(1, true),
                storage(2, false),
                storage(3, false),
            ],
        });
        let dl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("draws"),
            bind_group_layouts: &[Some(&draws_layout)],
            immediate_size: 0,
        });
        let draws = pipeline(&dl, &draws_module, "draws_main");
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Shader {
                module: "evaluator".into(),
                message: e.to_string(),
            });
        }
        Ok(Self {
            eval0,
            eval1,
            cvar,
            entropy,
            draws_layout,
            draws,
        })
    }
}
