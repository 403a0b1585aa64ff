//! `medxr convert`: a volume rewritten as NRRD, NIfTI-1 or MetaImage with its geometry and values.

use crate::cli::ConvertArgs;

pub fn run(args: ConvertArgs) -> Result<(), String> {
    let name = args
        .out
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    // A .mhd writes its data beside it, under the same stem: that file must not be the input either.
    let data_file = (name.ends_with(".mhd")).then(|| args.out.with_extension("raw"));
    let overwrites = |target: &std::path::Path| super::overwrites(target, &args.input);
    if overwrites(&args.out) || data_file.as_deref().is_some_and(overwrites) {
        return Err(format!(
            "{}: refusing to overwrite the input",
            args.out.display()
        ));
    }
    let volume = crate::load_volume(crate::Source {
        path: Some(args.input.clone()),
        frame: args.frame,
        series: args.series.clone(),
        ..crate::Source::default()
    })?;
    if name.ends_with(".nrrd") {
        medxr_volume::write::write_nrrd(&volume, &args.out, true)?;
    } else if name.ends_with(".nii.gz") {
        medxr_volume::write::write_nifti(&volume, &args.out, true)?;
    } else if name.ends_with(".nii") {
        medxr_volume::write::write_nifti(&volume, &args.out, false)?;
    } else if name.ends_with(".mha") || name.ends_with(".mhd") {
        medxr_volume::metaimage::write(&volume, &args.out)?;
    } else {
        return Err(format!(
            "{}: the output must end in .nrrd, .nii, .nii.gz, .mha or .mhd",
            args.out.display()
        ));
    }
    println!("wrote {}", args.out.display());
    Ok(())
}
