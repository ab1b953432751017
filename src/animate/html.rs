//! The page: one self-contained HTML file (the scene as JSON, the drawing code and the
//! style sheet inline; nothing is fetched).

use super::scene::Scene;

/// The drawing code (plain JavaScript, no library).
const SCRIPT: &str = include_str!("page.js");
/// The style sheet.
const STYLE: &str = include_str!("page.css");

/// Text made safe inside an HTML element.
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The animation page of `scene`.
pub fn page(scene: &Scene) -> Result<String, serde_json::Error> {
    // `<` occurs only inside JSON strings, where `\u003c` is the same character: nothing in
    // the data can close or open a script element.
    let json = serde_json::to_string(scene)?.replace('<', "\\u003c");
    let title = escape(&scene.title);
    Ok(format!(
        r#"<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="icon" href="data:,">
<title>{title}</title>
<style>
{STYLE}</style>
</head>
<body>
<h1 id="title">{title}</h1>
<div id="controls">
<button id="play" type="button">Play</button>
<label>speed <select id="speed">
<option value="0.25">0.25x</option><option value="0.5">0.5x</option><option value="1" selected>1x</option><option value="2">2x</option><option value="4">4x</option><option value="8">8x</option>
</select></label>
<input id="slider" type="range" min="0" max="1" step="any" value="0" aria-label="time">
<span id="clock">t = 0.00 s</span>
</div>
<div id="events"></div>
<div id="legend">Drawn to scale. Green arrows: lift (length {lift} h at the drone's weight; orange outside the force bounds). Purple dashes: altitude references. The ball turns red off the beam. Click an event or a plot to jump there; space plays and pauses.</div>
<div id="panels"></div>
<div id="plots"></div>
<script id="scene" type="application/json">{json}</script>
<script>
{SCRIPT}</script>
</body>
</html>
"#,
        lift = super::scene::LIFT_LENGTH,
    ))
}
