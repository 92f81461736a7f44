#!/usr/bin/env bash
# Browser check of the HTML reports: writes the report of a short simulated
# loop and the laser comparison's report of the simulated room, opens each
# in headless Chromium with ?selftest=1 (the landmark page moves its own
# step slider and records on <body data-selftest> whether the drawing
# changed; the laser page checks that both maps decoded, its figures are
# there and its own slider redraws), and fails unless both self-tests
# passed and the console logged no error.
#
# Usage: crates/eval/tests/browser/check_report.sh   (from anywhere)
# Needs: cargo, and `chromium` (or $CHROMIUM) on the PATH.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../../../.." && pwd)"
browser="${CHROMIUM:-chromium}"
if ! command -v "$browser" >/dev/null 2>&1; then
    echo "check_report: $browser not found (install Debian's chromium package)" >&2
    exit 2
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

# check_page NAME PAGE: the size and network checks, then the self-test in
# headless Chromium.
check_page() {
    local name="$1" page="$2"
    [ -s "$page" ] || { echo "check_report: $name: no report.html written" >&2; exit 1; }
    local size
    size=$(wc -c <"$page")
    if [ "$size" -gt 5000000 ]; then
        echo "check_report: $name: report.html is $size bytes (limit 5 MB)" >&2
        exit 1
    fi
    if grep -Eq '(src|href)="https?://' "$page"; then
        echo "check_report: $name: report.html loads something from the network" >&2
        exit 1
    fi
    "$browser" --headless --no-sandbox --disable-gpu --disable-background-networking \
        --disable-component-update --disable-sync --no-first-run \
        --user-data-dir="$work/profile-$name" --enable-logging=stderr --v=0 \
        --virtual-time-budget=5000 --dump-dom "file://$page?selftest=1" \
        >"$work/dom-$name.html" 2>"$work/console-$name.log" || true
    local verdict
    verdict=$(grep -o 'data-selftest="[^"]*"' "$work/dom-$name.html" | head -n 1 || true)
    if [ "$verdict" != 'data-selftest="pass"' ]; then
        echo "check_report: $name: self-test did not pass: ${verdict:-no verdict in the dumped DOM}" >&2
        tail -n 20 "$work/console-$name.log" >&2
        exit 1
    fi
    if grep -E 'Uncaught|console\.error|CONSOLE\(.*\).*[Ee]rror' "$work/console-$name.log" >&2; then
        echo "check_report: $name: the page logged console errors" >&2
        exit 1
    fi
    echo "check_report: $name: pass (report.html $size bytes, self-test passed, no console errors)"
}

(cd "$root" && cargo run --quiet -p diptych-eval --example loop_report -- "$work/report" 2 20 >/dev/null)
check_page landmark "$work/report/report.html"
(cd "$root" && cargo run --quiet --bin diptych -- compare sim:room --report "$work/laser" --quiet >/dev/null)
check_page laser "$work/laser/report.html"
