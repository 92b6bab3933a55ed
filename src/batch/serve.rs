//! `batch --status --serve`: a page on 127.0.0.1 that follows a running batch through its
//! reports folder (which any machine of the farm writes to): the counts, every task's state,
//! time, host and error, and the pictures the done tasks wrote, refreshed every two seconds.
//!
//! Routes: `/` (the page), `/batch.js`, `/batch.css` (compiled in), `/api/status` (JSON),
//! `/picture/TASK/K` (the K-th PNG a task's report lists among its writes, read from disk).
//! A picture is only ever a file some task's report says it wrote and whose name ends in
//! `.png`; the `Host` check and GET-only rule of the live preview apply.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use super::jobs::JobsFile;
use super::reports::{self, TaskState};
use crate::http::{Listener, Request, Response};
use crate::preview::server::{asset, host_allowed, text, with_common_headers};

const PAGE_HTML: &str = include_str!("page/index.html");
const PAGE_JS: &str = include_str!("page/batch.js");
const STYLE_CSS: &str = include_str!("page/batch.css");

/// Serves the status page of `jobs` on `127.0.0.1:port` until `stop` is set; `on_ready` gets
/// the page's address.
pub fn serve(jobs: &JobsFile, port: u16, stop: &Arc<AtomicBool>, on_ready: impl FnOnce(&str)) -> Result<(), String> {
    let listener = Listener::bind(port)?;
    let port = listener.addr().port();
    let jobs = jobs.clone();
    let server = listener.serve(0, Arc::new(move |request: Request| answer(&jobs, port, &request).into()))?;
    on_ready(&format!("http://127.0.0.1:{port}/"));
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    drop(server);
    Ok(())
}

fn answer(jobs: &JobsFile, port: u16, request: &Request) -> Response {
    if !host_allowed(request, port) {
        return text(403, "forbidden: this page answers only requests addressed to its loopback address");
    }
    if !(request.is("GET") || request.is("HEAD")) {
        return text(405, "method not allowed");
    }
    route(jobs, request.path())
}

fn route(jobs: &JobsFile, path: &str) -> Response {
    match path {
        "/" | "/index.html" => asset(PAGE_HTML, "text/html; charset=utf-8"),
        "/batch.js" => asset(PAGE_JS, "text/javascript; charset=utf-8"),
        "/batch.css" => asset(STYLE_CSS, "text/css; charset=utf-8"),
        "/api/status" => asset(&status(jobs).to_string(), "application/json; charset=utf-8"),
        _ => match picture(jobs, path) {
            Some(png) => with_common_headers(Response::new(200, png).with_header("Content-Type", "image/png")),
            None => text(404, "not found"),
        },
    }
}

/// The PNGs a task's report lists among its writes.
fn pictures(report: &reports::TaskReport) -> Vec<&std::path::Path> {
    report.writes.iter().map(|w| w.path.as_path()).filter(|p| p.extension().is_some_and(|e| e == "png")).collect()
}

/// Every task as its report has it (files not hashed again), with counts.
fn status(jobs: &JobsFile) -> serde_json::Value {
    let now = reports::now();
    let mut counts = std::collections::BTreeMap::<&str, usize>::new();
    let tasks: Vec<serde_json::Value> = jobs
        .tasks
        .iter()
        .map(|t| {
            let report = reports::read_report(&reports::report_path(jobs, t));
            let state = reports::state_of(jobs, t, report.clone(), false);
            *counts.entry(state.word()).or_default() += 1;
            let mut o = serde_json::json!({ "task": t.name, "index": t.index, "state": state.word() });
            if let Some(r) = &report {
                o["host"] = r.host.clone().into();
                o["started"] = r.started.into();
                o["pictures"] = pictures(r).len().into();
                match r.seconds {
                    Some(s) => o["seconds"] = s.into(),
                    None => o["running_for"] = (now - r.started).max(0.0).into(),
                }
            }
            if let TaskState::Failed(why) | TaskState::Stale(why) = &state {
                o["why"] = why.lines().next().unwrap_or("").into();
            }
            o
        })
        .collect();
    serde_json::json!({ "jobs": jobs.path.display().to_string(), "counts": counts, "tasks": tasks })
}

/// `/picture/TASK/K`: the bytes of the K-th PNG task TASK (by index) wrote.
fn picture(jobs: &JobsFile, path: &str) -> Option<Vec<u8>> {
    let (task, k) = path.strip_prefix("/picture/")?.split_once('/')?;
    let (task, k): (usize, usize) = (task.parse().ok()?, k.parse().ok()?);
    let report = reports::read_report(&reports::report_path(jobs, jobs.tasks.get(task)?))?;
    let file = *pictures(&report).get(k)?;
    regionink_core::context::read_regular_file(file).ok()
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_page_loads_nothing_from_elsewhere() {
        for (name, text) in
            [("index.html", super::PAGE_HTML), ("batch.js", super::PAGE_JS), ("batch.css", super::STYLE_CSS)]
        {
            for pattern in ["http://", "https://", "//cdn", "@import"] {
                assert!(!text.contains(pattern), "{name} mentions {pattern}");
            }
        }
    }
}
