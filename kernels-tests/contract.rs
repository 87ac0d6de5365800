//! The kernel contract (docs/kernels.md): every declared kernel, in every variant, against
//! its composed WGSL as naga reads it. The parameter block at slot 0 has the Rust mirror's
//! size and member names and offsets; every declared binding is at its slot with its name
//! and access, and the WGSL has no undeclared one; the entry points are exactly the declared
//! ones, with their workgroup sizes, each using exactly its declared bindings.

use std::collections::{BTreeMap, BTreeSet};

use naga::{AddressSpace, ImageClass, ImageDimension, ScalarKind, StorageAccess, TypeInner};
use ragdrive::gpu::kernel::{Access, KernelModule, PARAMS_SLOT};
use ragdrive::kernels::ALL;

use crate::naga_validation::{module_and_info, modules};

/// A resource of the WGSL: its variable's name and address space.
struct Resource {
    name: String,
    space: AddressSpace,
    handle: naga::Handle<naga::GlobalVariable>,
}

/// How one module departs from its kernel's declaration, one line per difference.
fn contract_errors(src: KernelModule) -> Vec<String> {
    let kernel = src.kernel;
    let name = src.name();
    let (module, info) = module_and_info(src);
    let mut errors = Vec::new();
    let mut error = |e: String| errors.push(format!("{name}: {e}"));

    let mut resources = BTreeMap::new();
    for (handle, var) in module.global_variables.iter() {
        if let Some(binding) = &var.binding {
            if binding.group != 0 {
                error(format!("`{:?}` is in bind group {}, not 0", var.name, binding.group));
            }
            let resource = Resource { name: var.name.clone().unwrap_or_default(), space: var.space, handle };
            resources.insert(binding.binding, resource);
        }
    }

    match resources.get(&PARAMS_SLOT) {
        None => error(format!("no parameter block at binding {PARAMS_SLOT}")),
        Some(params) => {
            if params.space != AddressSpace::Uniform {
                error(format!("binding {PARAMS_SLOT} is {:?}, not a uniform", params.space));
            }
            let ty = module.global_variables[params.handle].ty;
            let mut layouter = naga::proc::Layouter::default();
            layouter.update(module.to_ctx()).expect("layouts of a validated module");
            let size = layouter[ty].size as usize;
            if size != kernel.params.size {
                error(format!("WGSL Params is {size} bytes, the Rust mirror {} bytes", kernel.params.size));
            }
            match &module.types[ty].inner {
                TypeInner::Struct { members, .. } => {
                    let wgsl: Vec<(&str, usize)> =
                        members.iter().map(|m| (m.name.as_deref().unwrap_or("?"), m.offset as usize)).collect();
                    if wgsl != kernel.params.fields {
                        error(format!(
                            "Params members (name, offset) differ\n  WGSL: {wgsl:?}\n  Rust: {:?}",
                            kernel.params.fields
                        ));
                    }
                }
                other => error(format!("the parameter block is {other:?}, not a struct")),
            }
        }
    }

    for binding in kernel.bindings {
        let Some(resource) = resources.get(&binding.slot) else {
            error(format!("binding `{}` is declared at slot {}, the WGSL has none there", binding.name, binding.slot));
            continue;
        };
        if resource.name != binding.name {
            error(format!("slot {} is `{}` in the WGSL, declared `{}`", binding.slot, resource.name, binding.name));
        }
        let space = match binding.access {
            Access::Read => AddressSpace::Storage { access: StorageAccess::LOAD },
            Access::ReadWrite => AddressSpace::Storage { access: StorageAccess::LOAD | StorageAccess::STORE },
            Access::Uniform => AddressSpace::Uniform,
        };
        // The weights `w` of a texture variant are a `texture_2d<u32>` instead
        // (words_texture.wgsl), which the recorder binds a weight texture's view to.
        let weight_texture = TypeInner::Image {
            dim: ImageDimension::D2,
            arrayed: false,
            class: ImageClass::Sampled { kind: ScalarKind::Uint, multi: false },
        };
        let is_texture = resource.space == AddressSpace::Handle
            && module.types[module.global_variables[resource.handle].ty].inner == weight_texture;
        let texture_ok = is_texture
            && binding.access == Access::Read
            && binding.name == "w"
            && src.variant.name.ends_with("_texture");
        if resource.space != space && !texture_ok {
            error(format!("`{}` is {:?} in the WGSL, declared {:?}", binding.name, resource.space, binding.access));
        }
    }
    for (slot, resource) in &resources {
        if *slot != PARAMS_SLOT && !kernel.bindings.iter().any(|b| b.slot == *slot) {
            error(format!("the WGSL binds `{}` at slot {slot}, which is not declared", resource.name));
        }
    }

    let in_wgsl: BTreeSet<&str> = module.entry_points.iter().map(|e| e.name.as_str()).collect();
    let declared: BTreeSet<&str> = kernel.entries.iter().map(|e| e.name).collect();
    if in_wgsl != declared {
        error(format!("entry points differ\n  WGSL: {in_wgsl:?}\n  declared: {declared:?}"));
    }
    for (index, ep) in module.entry_points.iter().enumerate() {
        let Some(entry) = kernel.entry(&ep.name) else { continue };
        if ep.workgroup_size != entry.workgroup_size {
            error(format!(
                "`{}` has workgroup size {:?}, declared {:?}",
                ep.name, ep.workgroup_size, entry.workgroup_size
            ));
        }
        let uses = info.get_entry_point(index);
        let used: BTreeSet<&str> =
            resources.values().filter(|r| !uses[r.handle].is_empty()).map(|r| r.name.as_str()).collect();
        let mut want = BTreeSet::new();
        if let Some(params) = resources.get(&PARAMS_SLOT) {
            want.insert(params.name.as_str());
        }
        for b in entry.bindings {
            match kernel.binding(b) {
                Some(binding) => want.insert(binding.name),
                None => {
                    error(format!("`{}` lists `{b}`, which the kernel does not declare", ep.name));
                    false
                }
            };
        }
        if used != want {
            error(format!("`{}` uses {used:?}, declared {want:?}", ep.name));
        }
    }
    errors
}

#[test]
fn every_kernel_matches_its_declaration() {
    let errors: Vec<String> = modules().flat_map(contract_errors).collect();
    assert!(errors.is_empty(), "{} contract differences:\n{}", errors.len(), errors.join("\n"));
}

/// Module names are the pipeline cache's keys and the shader labels.
#[test]
fn module_names_are_unique_and_every_kernel_has_a_variant() {
    let mut seen = BTreeSet::new();
    for kernel in ALL {
        assert!(!kernel.variants.is_empty(), "kernel `{}` declares no variant", kernel.name);
        for module in kernel.modules() {
            assert!(seen.insert(module.name()), "two modules are called `{}`", module.name());
        }
    }
}

/// Every file in shaders/ is composed into some declared kernel, so none is left unchecked.
#[test]
fn every_shader_file_belongs_to_a_kernel() {
    let used: BTreeSet<&str> = modules().flat_map(|m| m.composition().files).map(|f| f.name).collect();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    for entry in std::fs::read_dir(&dir).unwrap() {
        let file = entry.unwrap().file_name().into_string().unwrap();
        assert!(used.contains(file.as_str()), "shaders/{file} is not composed into any kernel of `kernels::ALL`");
    }
}
