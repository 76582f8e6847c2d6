//! Feeds ply-rs the malformed inputs complete4d's reader must survive and says, for each, whether
//! ply-rs returned an error, returned data, or panicked.

fn main() {
    let header = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    let mut truncated = header.as_bytes().to_vec();
    truncated.extend_from_slice(&[0u8; 20]);
    let huge = "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    let bad_list = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n3 0 1\n";
    let ascii_short = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n";
    let no_magic = "format ascii 1.0\nend_header\n";
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("truncated binary body", truncated),
        ("face list shorter than its count", bad_list.as_bytes().to_vec()),
        ("ascii body with a missing row", ascii_short.as_bytes().to_vec()),
        ("no magic line", no_magic.as_bytes().to_vec()),
        // Last: an allocation failure aborts the process rather than panicking.
        ("4e9 vertices declared, none present", huge.as_bytes().to_vec()),
    ];
    for (name, bytes) in cases {
        let r = std::panic::catch_unwind(|| ply_rs_comparison::read_vertices(&mut &bytes[..]));
        let what = match r {
            Ok(Ok(v)) => format!("returned {} vertices without an error", v.len()),
            Ok(Err(e)) => format!("error: {e}"),
            Err(_) => "PANICKED".to_string(),
        };
        println!("{name:<40} {what}");
    }
}
