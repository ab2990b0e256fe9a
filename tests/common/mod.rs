//! Helpers shared by the test crates (each uses a part of them).
#![allow(dead_code)]

use std::path::Path;

/// The headless browser to run the viewer in: Chromium where installed, else `None` (the
/// test is skipped, said once), unless `FOOTFALL_BROWSER_TEST` asks for it (`.ci/run` sets
/// it after installing Chromium): then a missing browser fails.
pub fn browser() -> Option<&'static str> {
    let found = ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|b| {
            std::process::Command::new(b)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        });
    if found.is_none() {
        assert!(
            std::env::var_os("FOOTFALL_BROWSER_TEST").is_none(),
            "FOOTFALL_BROWSER_TEST is set but no Chromium was found"
        );
        println!("no Chromium on this machine: skipped (.ci/run installs it)");
    }
    found
}

/// Runs headless Chromium (fresh profile, nothing fetched) on `url` with `extra` and returns
/// what it printed.
pub fn chromium(browser: &str, profile: &Path, url: &str, extra: &str) -> String {
    let _ = std::fs::remove_dir_all(profile);
    let out = std::process::Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--hide-scrollbars",
            "--window-size=1600,1200",
            "--virtual-time-budget=3000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(extra)
        .arg(url)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{browser} {extra} {url} failed: {out:?}"
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The inside of the element `<tag id="id" ...>` in `dom`, up to the first `</tag>`.
pub fn element<'a>(dom: &'a str, tag: &str, id: &str) -> &'a str {
    let open = format!("<{tag} id=\"{id}\"");
    let Some(at) = dom.find(&open) else {
        panic!("no {open} in the page");
    };
    let inside = &dom[at..];
    let inside = &inside[inside.find('>').unwrap() + 1..];
    &inside[..inside.find(&format!("</{tag}>")).unwrap_or(inside.len())]
}

/// The value of `<body data-NAME="...">` in `dom`.
pub fn body_data(dom: &str, name: &str) -> String {
    let body = dom
        .split("<body")
        .nth(1)
        .and_then(|b| b.split('>').next())
        .unwrap_or_default();
    body.split(&format!(" data-{name}=\""))
        .nth(1)
        .and_then(|v| v.split('"').next())
        .unwrap_or_else(|| panic!("no data-{name} in <body{body}>"))
        .to_string()
}
