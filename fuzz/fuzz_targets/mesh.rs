//! Any bytes as an STL, OBJ, PLY or GLB file (the first byte picks which): an error or a mesh,
//! never a panic or an unbounded allocation.
#![no_main]
use libfuzzer_sys::fuzz_target;
use medxr_mesh::export::Format;

fuzz_target!(|data: &[u8]| {
    let Some((&pick, bytes)) = data.split_first() else {
        return;
    };
    let format = [Format::Stl, Format::Obj, Format::Ply, Format::Glb][pick as usize % 4];
    let _ = medxr_mesh::readers::parse(bytes, format);
});
