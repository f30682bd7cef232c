//! The compute pipelines and their bind-group layouts (held by the
//! [`GpuContext`](super::GpuContext), used by the evaluator's dispatches). The layouts and the
//! draws' pipeline are compiled once per device; the evaluator's two pipelines once per device
//! and conflict kind, when the first evaluator of that kind is created (the kind's WGSL
//! functions are part of their module, `crate::scenario::conflict`).

use super::{GpuError, shaders};
use crate::scenario::Interaction;
use std::sync::{Arc, Mutex};

/// The evaluator's pipelines of one conflict kind.
pub struct EvalPipelines {
    pub(super) cvar: wgpu::ComputePipeline,
    pub(super) entropy: wgpu::ComputePipeline,
}

/// The compiled pipelines and their layouts.
pub struct Pipelines {
    pub(super) eval0: wgpu::BindGroupLayout,
    pub(super) eval1: wgpu::BindGroupLayout,
    eval_layout: wgpu::PipelineLayout,
    /// The evaluator's pipelines by conflict kind, compiled on first use.
    eval: Mutex<Vec<(&'static str, Arc<EvalPipelines>)>>,
    pub(super) draws_layout: wgpu::BindGroupLayout,
    pub(super) draws: wgpu::ComputePipeline,
}

fn compute_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    ep: &str,
) -> wgpu::ComputePipeline {
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(ep),
        layout: Some(layout),
        module,
        entry_point: Some(ep),
        compilation_options: wgpu::PipelineCompilationOptions::default(),
        cache: None,
    })
}

fn compile(device: &wgpu::Device, m: &shaders::ShaderModule) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(m.name),
        source: wgpu::ShaderSource::Wgsl(m.source.as_str().into()),
    })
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
        let draws_module = compile(device, &shaders::draws_module());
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
        let draws = compute_pipeline(device, &dl, &draws_module, "draws_main");
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Shader {
                module: "draws".into(),
                message: e.to_string(),
            });
        }
        Ok(Self {
            eval0,
            eval1,
            eval_layout,
            eval: Mutex::new(Vec::new()),
            draws_layout,
            draws,
        })
    }

    /// The evaluator's pipelines for `interaction`'s conflict kind, compiled on first use.
    pub(crate) fn evaluator(
        &self,
        device: &wgpu::Device,
        interaction: &Interaction,
    ) -> Result<Arc<EvalPipelines>, GpuError> {
        let kind = interaction.kind();
        let mut cache = self.eval.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, p)) = cache.iter().find(|(k, _)| *k == kind) {
            return Ok(p.clone());
        }
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = compile(device, &shaders::evaluator_module(interaction));
        let p = Arc::new(EvalPipelines {
            cvar: compute_pipeline(device, &self.eval_layout, &module, "cvar_main"),
            entropy: compute_pipeline(device, &self.eval_layout, &module, "entropy_main"),
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Shader {
                module: format!("evaluator ({kind})"),
                message: e.to_string(),
            });
        }
        cache.push((kind, p.clone()));
        Ok(p)
    }
}
