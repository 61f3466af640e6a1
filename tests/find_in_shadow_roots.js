// The first element under `root` that matches `selector`, searched through every shadow root
// (Panel renders its widgets in them). Shared by tests/test_app_browser.py and
// benchmarks/bench_app.py, which prepend it to the scripts they run in the page.
function find(root, selector) {
  const hit = root.querySelector(selector);
  if (hit) return hit;
  for (const el of root.querySelectorAll('*')) {
    if (el.shadowRoot) { const deep = find(el.shadowRoot, selector); if (deep) return deep; }
  }
  return null;
}
