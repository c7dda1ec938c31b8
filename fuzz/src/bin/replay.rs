//! Runs one target on files (or every file in folders): `replay TARGET PATH…`. Prints how many
//! inputs ran; a panic is a bug (the input is the reproducer). Without AFL, for regressions.

fn main() {
    let mut args = std::env::args().skip(1);
    let name = args.next().expect("replay TARGET PATH…");
    let target = appl_fuzz::target(&name).unwrap_or_else(|| panic!("unknown target {name}"));
    let mut n = 0;
    for p in args {
        let p = std::path::PathBuf::from(p);
        let files: Vec<_> = if p.is_dir() {
            std::fs::read_dir(&p).unwrap().flatten().map(|e| e.path()).filter(|f| f.is_file()).collect()
        } else {
            vec![p]
        };
        for f in files {
            let t = std::time::Instant::now();
            target(&std::fs::read(&f).unwrap());
            let ms = t.elapsed().as_millis();
            if ms > 1000 {
                eprintln!("slow: {} took {ms} ms", f.display());
            }
            n += 1;
        }
    }
    println!("{name}: {n} inputs, no panic");
}
