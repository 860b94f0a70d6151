//! The playground page in a real headless Chromium (Debian's `chromium`; `.ci/run` and
//! `scripts/test` install it) against `tpdg serve --listen 127.0.0.1:0` (the binary): it loads without a
//! console error, shows the nominal fuel as the API gives it, draws the plots, re-solves when a
//! form value changes, names the field of an API error next to it, and a screenshot is written
//! (`$CARGO_TARGET_TMPDIR/playground.png`). The page's size and caching are checked over HTTP.

use std::path::PathBuf;
use std::process::Child;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use headless_chrome::protocol::cdp::Page::CaptureScreenshotFormatOption;
use headless_chrome::protocol::cdp::types::Event;
use headless_chrome::{Browser, LaunchOptions, Tab};
use serde_json::{Value, json};
use tpdg::{Config, Theta};

mod common;
use common::TestServer;

/// `tpdg serve` on a free loopback port (no gRPC), killed on drop.
struct Serve {
    child: Child,
    base: String,
}

impl Serve {
    fn start() -> Self {
        let (child, addr) = common::spawn_serve(&[("TPDG__SERVER__GRPC_LISTEN", "")]);
        Serve {
            child,
            base: format!("http://{addr}"),
        }
    }

    fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }
}

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn chromium() -> PathBuf {
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.is_file())
        .expect("the browser test needs Debian's chromium: apt-get install -y chromium")
}

/// The API's own answer for `theta`, to compare the page with.
fn api_fuel(s: &Serve, theta: &Value) -> f64 {
    let mut r = ureq::post(&s.url("/solve"))
        .header("Content-Type", "application/json")
        .send(json!({ "theta": theta, "include_trajectory": false }).to_string())
        .unwrap();
    let v: Value = serde_json::from_str(&r.body_mut().read_to_string().unwrap()).unwrap();
    v["fuel_kg"].as_f64().expect("optimal")
}

fn eval(tab: &Tab, js: &str) -> Value {
    tab.evaluate(js, true)
        .unwrap_or_else(|e| panic!("evaluate {js}: {e}"))
        .value
        .unwrap_or(Value::Null)
}

/// Waits until `js` evaluates to true (the page solves asynchronously).
fn wait_for(tab: &Tab, js: &str, what: &str) {
    let end = Instant::now() + Duration::from_secs(30);
    while Instant::now() < end {
        if eval(tab, js) == Value::Bool(true) {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let status = eval(tab, "document.getElementById('status').textContent");
    panic!("timed out waiting for {what} (status: {status})");
}

#[test]
fn the_playground_solves_draws_and_resolves_in_a_real_browser() {
    let s = Serve::start();
    let browser = Browser::new(
        LaunchOptions::default_builder()
            .path(Some(chromium()))
            .headless(true)
            // Root in CI: Chromium's sandbox needs an unprivileged user.
            .sandbox(false)
            .window_size(Some((1400, 1700)))
            .idle_browser_timeout(Duration::from_secs(120))
            .build()
            .unwrap(),
    )
    .expect("launch chromium");
    let tab = browser.new_tab().unwrap();
    let problems: Arc<Mutex<Vec<String>>> = Arc::default();
    let sink = problems.clone();
    tab.add_event_listener(Arc::new(move |event: &Event| {
        let msg = match event {
            Event::RuntimeExceptionThrown(e) => Some(format!(
                "exception: {}",
                e.params
                    .exception_details
                    .exception
                    .as_ref()
                    .and_then(|x| x.description.clone())
                    .unwrap_or_else(|| e.params.exception_details.text.clone())
            )),
            Event::RuntimeConsoleAPICalled(e)
                if format!("{:?}", e.params.Type).eq_ignore_ascii_case("error") =>
            {
                Some(format!("console.error: {:?}", e.params.args))
            }
            Event::LogEntryAdded(e)
                if format!("{:?}", e.params.entry.level).eq_ignore_ascii_case("error") =>
            {
                Some(format!("log: {}", e.params.entry.text))
            }
            _ => None,
        };
        if let Some(m) = msg {
            sink.lock().unwrap().push(m);
        }
    }))
    .unwrap();
    tab.enable_runtime().unwrap();
    tab.enable_log().unwrap();

    // Load: the nominal theta is solved on arrival.
    tab.navigate_to(&s.url("/"))
        .unwrap()
        .wait_until_navigated()
        .unwrap();
    wait_for(
        &tab,
        "document.body.dataset.solves === '1'",
        "the first answer",
    );
    let nominal = serde_json::to_value(Theta::nominal()).unwrap();
    let want = format!("{:.1}", api_fuel(&s, &nominal));
    assert_eq!(
        eval(&tab, "document.getElementById('fuel').textContent"),
        Value::String(want.clone())
    );
    assert_eq!(
        eval(&tab, "document.getElementById('tpdg-status').textContent"),
        "optimal"
    );
    // The trajectory (SVG paths with one point per node) and the uPlot canvases are drawn.
    let points = eval(
        &tab,
        "document.querySelector('#plot-ground path.traj').getAttribute('d').split('L').length",
    );
    assert_eq!(points, json!(50), "one ground-track point per node");
    for id in ["plot-thrust", "plot-tilt", "plot-mass", "plot-speed"] {
        assert_eq!(
            eval(
                &tab,
                &format!("document.querySelectorAll('#{id} canvas').length > 0")
            ),
            Value::Bool(true),
            "{id} has no canvas"
        );
    }
    assert_eq!(
        eval(
            &tab,
            "document.querySelectorAll('#plot-tight rect.cell').length"
        ),
        json!(8 * 50 - 3),
        "one cell per catalogue entry"
    );
    // The shared view: the URL now holds the theta.
    let href = eval(&tab, "location.search").as_str().unwrap().to_string();
    assert!(href.contains("theta="), "{href}");

    // A changed form value re-solves, and the page shows the API's fuel for the new theta.
    eval(
        &tab,
        "document.getElementById('r0_0').value = '1500'; \
         document.getElementById('solve').click(); true",
    );
    wait_for(&tab, "document.body.dataset.solves === '2'", "the re-solve");
    let mut moved = nominal.clone();
    moved["r0"][0] = json!(1500.0);
    let want2 = format!("{:.1}", api_fuel(&s, &moved));
    assert_ne!(want, want2, "the new theta costs a different fuel");
    assert_eq!(
        eval(&tab, "document.getElementById('fuel').textContent"),
        Value::String(want2)
    );

    // The full search for comparison.
    eval(&tab, "document.getElementById('full').click(); true");
    wait_for(
        &tab,
        "document.getElementById('full-status').textContent === 'optimal'",
        "the full search",
    );

    let png = tab
        .capture_screenshot(CaptureScreenshotFormatOption::Png, None, None, true)
        .unwrap();
    let shot = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("playground.png");
    std::fs::write(&shot, &png).unwrap();
    assert!(png.starts_with(b"\x89PNG") && png.len() > 20_000);
    println!("screenshot: {}", shot.display());

    // An invalid value: the API's error is shown next to the field it names.
    eval(
        &tab,
        "document.getElementById('glideslope_deg').value = '120'; \
         document.getElementById('solve').click(); true",
    );
    wait_for(
        &tab,
        "document.querySelector('.err[data-for=\"glideslope_deg\"]').textContent.includes('invalid_theta')",
        "the field error",
    );
    assert_eq!(
        eval(
            &tab,
            "document.getElementById('glideslope_deg').classList.contains('bad')"
        ),
        Value::Bool(true)
    );

    let problems = problems.lock().unwrap().clone();
    // The invalid request above is answered 422, which Chromium logs as a failed resource load;
    // that one is expected, nothing else is.
    let unexpected: Vec<&String> = problems.iter().filter(|m| !m.contains("422")).collect();
    assert!(unexpected.is_empty(), "console errors: {unexpected:?}");
}

#[test]
fn the_page_is_small_and_cached_by_etag() {
    let s = TestServer::start(Config::default());
    let mut total = 0;
    for path in [
        "/",
        "/assets/app.js",
        "/assets/app.css",
        "/assets/uPlot.iife.min.js",
        "/assets/uPlot.min.css",
    ] {
        let mut r = ureq::get(&s.url(path)).call().unwrap();
        assert_eq!(r.status(), 200, "{path}");
        let etag = r.headers()["etag"].to_str().unwrap().to_string();
        assert_eq!(r.headers()["cache-control"], "no-cache");
        total += r.body_mut().read_to_vec().unwrap().len();
        // The browser's revalidation: same ETag, 304 and no body.
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .build()
            .into();
        let mut again = agent
            .get(&s.url(path))
            .header("If-None-Match", &etag)
            .call()
            .unwrap();
        assert_eq!(again.status(), 304, "{path}");
        assert!(again.body_mut().read_to_vec().unwrap().is_empty());
        // A compressing proxy hands the tag back weak: still the same file.
        let weak = agent
            .get(&s.url(path))
            .header("If-None-Match", &format!("W/{etag}"))
            .call()
            .unwrap();
        assert_eq!(weak.status(), 304, "{path}");
    }
    assert!(total < 2_000_000, "page and assets are {total} bytes");
    assert_eq!(total, tpdg::server::playground::total_bytes());
    // Nothing the page loads is outside the service.
    let page = ureq::get(&s.url("/"))
        .call()
        .unwrap()
        .body_mut()
        .read_to_string()
        .unwrap();
    assert!(!page.contains("http://") && !page.contains("https://"));
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into();
    assert_eq!(
        agent
            .get(&s.url("/assets/nope.js"))
            .call()
            .unwrap()
            .status(),
        404
    );
    // The playground can be switched off.
    let mut cfg = Config::default();
    cfg.server.playground = false;
    let off = TestServer::start(cfg);
    assert_eq!(agent.get(&off.url("/")).call().unwrap().status(), 404);
}
