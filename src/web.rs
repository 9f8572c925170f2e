//! The browser entry of the inspection tool (wasm32, feature `gui`).
//!
//! 1. Route `log` records to the browser console.
//! 2. Find the `<canvas>` of the page by id (web/index.html).
//! 3. Start eframe's [`eframe::WebRunner`] on it with the inspection tool
//!    ([`crate::app::CanopusApp`], its state restored from the page's local storage); eframe's
//!    panic handler logs a panic to the console, and a start failure replaces the loading text.
//!
//! The binary's wasm `main` calls [`start`] (web/index.html, scripts/web_build.sh).

use eframe::wasm_bindgen::JsCast as _;
use eframe::web_sys;

/// Id of the element that shows "Loading…" until the app runs (web/index.html).
const LOADING_ID: &str = "loading_text";

/// Starts the app on the canvas `canvas_id`; returns at once, the app runs on the page.
pub fn start(canvas_id: &str) {
    eframe::WebLogger::init(log::LevelFilter::Info).ok();
    let canvas_id = canvas_id.to_owned();
    wasm_bindgen_futures::spawn_local(async move {
        let started = match canvas(&canvas_id) {
            Ok(c) => eframe::WebRunner::new().start(c, eframe::WebOptions::default(), Box::new(create_app)).await,
            Err(e) => Err(e),
        };
        match started {
            Ok(()) => set_loading_text(None),
            Err(e) => {
                log::error!("canopus: the app did not start: {e:?}");
                set_loading_text(Some("The app did not start; see the browser console."));
            }
        }
    });
}

fn create_app(
    cc: &eframe::CreationContext<'_>,
) -> Result<Box<dyn eframe::App>, Box<dyn std::error::Error + Send + Sync>> {
    let state = crate::app::web::restored_state(cc.storage);
    log::info!("canopus: app started");
    Ok(Box::new(crate::app::CanopusApp::new(state, &crate::app::Launch::default())))
}

fn document() -> Result<web_sys::Document, eframe::wasm_bindgen::JsValue> {
    web_sys::window().and_then(|w| w.document()).ok_or_else(|| "no document".into())
}

fn canvas(id: &str) -> Result<web_sys::HtmlCanvasElement, eframe::wasm_bindgen::JsValue> {
    let el = document()?.get_element_by_id(id).ok_or_else(|| format!("no element with id '{id}'"))?;
    el.dyn_into::<web_sys::HtmlCanvasElement>().map_err(|_| format!("element '{id}' is not a <canvas>").into())
}

/// Removes the loading text (`None`) or replaces it with a message.
fn set_loading_text(msg: Option<&str>) {
    let Some(el) = document().ok().and_then(|d| d.get_element_by_id(LOADING_ID)) else { return };
    match msg {
        None => el.remove(),
        Some(m) => el.set_inner_html(m),
    }
}
