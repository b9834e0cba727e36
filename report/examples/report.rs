//! Writes the report of an `arena paper` directory: `cargo run -p arena-report --example report -- DIR`.

fn main() -> anyhow::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .ok_or_else(|| anyhow::anyhow!("usage: report DIR"))?;
    let out = arena_report::write_report(std::path::Path::new(&dir))?;
    println!("{}", out.markdown.display());
    for f in &out.figures {
        println!("{}", f.display());
    }
    Ok(())
}
