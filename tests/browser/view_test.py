#!/usr/bin/python3
"""view_test.py: `blendseg view` pages in a real browser (headless Chromium
with software WebGL).

  view_test.py segment|edit --blendseg BIN --server BIN --work DIR

Starts a blendseg-server on a free loopback port, writes the sample part,
segments it (segment) or edits it (edit) with --html, then
  segment: snapshots the page with `blendseg view --png` (flat colours, no
    overlays), loads it again with --dump-dom for the page's #status and
    #stats, and checks that the page logged no error and that every class
    colour of the legend covers about the share of the picture that the
    page's camera projects the class onto (#stats.projected_px);
  edit: switches with the page's buttons and checks that the before and
    after pictures differ, that both show the class colours outside the edit
    zone, the zone highlight, the replaced source faces in grey without it,
    and that no error was logged.
Exits 77 (ctest: skipped) with a message when Chromium or three.js is absent.
"""
import argparse
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time

sys.dont_write_bytecode = True  # no __pycache__ in the source tree
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import png  # noqa: E402

SIZE = (900, 600)
FLAT = "ui=0&light=0&traj=0&edges=0"  # exact legend colours, nothing drawn over them
BACKGROUND = (0x1d, 0x21, 0x26)


def skip(message):
    print(f"SKIPPED: {message}")
    sys.exit(77)


def find_browser():
    env = os.environ.get("BLENDSEG_BROWSER")
    if env:
        return env if os.access(env, os.X_OK) else None
    for name in ("chromium-headless-shell", "chromium"):
        path = shutil.which(name)
        if path:
            return path
    return None


def run(cmd, **kw):
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300, **kw)
    if result.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} exited {result.returncode}:\n"
                             f"{result.stdout}\n{result.stderr}")
    return result


def start_server(binary, work):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    log = open(os.path.join(work, "server.log"), "w")
    proc = subprocess.Popen([binary, f"--listen=127.0.0.1:{port}"], stdout=log, stderr=log)
    return proc, f"127.0.0.1:{port}"


def wait_healthy(blendseg, target):
    deadline = time.time() + 30
    while time.time() < deadline:
        if subprocess.run([blendseg, "health", "--server", target],
                          capture_output=True).returncode == 0:
            return
        time.sleep(0.2)
    raise AssertionError(f"server at {target} did not become healthy")


def dump_dom(browser, html, fragment, work):
    """Loads the page like `blendseg view --png` does; returns (status, stats,
    console errors from the browser's log)."""
    profile = os.path.join(work, f"profile-{time.time_ns()}")
    url = "file://" + os.path.abspath(html) + "#" + fragment
    cmd = [browser, "--headless", "--no-sandbox", "--use-angle=swiftshader",
           "--enable-unsafe-swiftshader", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run",
           "--hide-scrollbars", "--force-device-scale-factor=1", "--enable-logging=stderr",
           "--v=0", f"--user-data-dir={profile}", f"--window-size={SIZE[0]},{SIZE[1]}",
           "--virtual-time-budget=30000", "--dump-dom", url]
    result = run(cmd)
    status = re.search(r'<div id="status">([^<]*)</div>', result.stdout)
    stats = re.search(r'<div id="stats">([^<]*)</div>', result.stdout)
    # Every console message counts (the page logs none), except the
    # software GL driver's performance notes.
    errors = [line for line in result.stderr.splitlines()
              if ("CONSOLE" in line or "Uncaught" in line)
              and "GL Driver Message (OpenGL, Performance" not in line]
    return (status.group(1) if status else "(no #status)",
            json.loads(stats.group(1).replace("&quot;", '"')) if stats else None, errors)


def check_page(browser, html, fragment, work):
    status, stats, errors = dump_dom(browser, html, fragment, work)
    print(f"page #{fragment}: {status}")
    assert status.startswith("ok "), f"the page reports: {status}"
    assert not errors, "the browser logged errors:\n" + "\n".join(errors)
    return stats


def snapshot(blendseg, folder, fragment, out, rows_out=None):
    run([blendseg, "view", folder, "--png", out, "--size", f"{SIZE[0]}x{SIZE[1]}",
         "--page-options", fragment])
    width, height, rows = png.read_png(out)
    assert (width, height) == SIZE, f"{out} is {width}x{height}, expected {SIZE}"
    if rows_out is not None:
        rows_out.extend(rows)
    return png.colour_counts(rows)


def interior_pixel(rows, rgb):
    """A pixel of colour rgb whose 7x7 neighbourhood has that colour too,
    nearest the picture's centre; None when there is none."""
    want, best = bytes(rgb), None
    for y in range(3, SIZE[1] - 3, 4):
        for x in range(3, SIZE[0] - 3, 4):
            if rows[y][3 * x:3 * x + 3] != want:
                continue
            if all(rows[y + dy][3 * (x - 3):3 * (x + 4)] == want * 7 for dy in range(-3, 4)):
                d = (x - SIZE[0] / 2) ** 2 + (y - SIZE[1] / 2) ** 2
                if best is None or d < best[0]:
                    best = (d, x, y)
    return best[1:] if best else None


def picked_info(browser, html, fragment, work):
    """#info after the page's #pick: the hover / click text."""
    profile = os.path.join(work, f"profile-{time.time_ns()}")
    cmd = [browser, "--headless", "--no-sandbox", "--use-angle=swiftshader",
           "--enable-unsafe-swiftshader", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run",
           "--hide-scrollbars", "--force-device-scale-factor=1", f"--user-data-dir={profile}",
           f"--window-size={SIZE[0]},{SIZE[1]}", "--virtual-time-budget=30000", "--dump-dom",
           "file://" + os.path.abspath(html) + "#" + fragment]
    out = run(cmd).stdout
    info = re.search(r'<div id="info" class="panel hidden">([^<]*)</div>', out)
    return info.group(1) if info else ""


def near(counts, rgb, tolerance=2):
    """Pixels within `tolerance` per channel of rgb."""
    return sum(n for c, n in counts.items()
               if all(abs(a - b) <= tolerance for a, b in zip(c, rgb)))


def zone_pixels(counts):
    # The zone overlay is magenta (#ff2bd6) at 45 % over the surface.
    return sum(n for (r, g, b), n in counts.items() if r > 180 and b > 120 and g < 150)


def test_segment(args, target, browser):
    part = os.path.join(args.work, "part.ply")
    folder = os.path.join(args.work, "seg")
    run([args.blendseg, "sample", part])
    run([args.blendseg, "segment", part, "--out", folder, "--html", "--server", target])
    assert os.path.isfile(os.path.join(folder, "view.html"))
    stats = check_page(browser, os.path.join(folder, "view.html"), FLAT, args.work)
    # The page's classes are result.json's: area per class from the page's
    # own mesh against the patches' areas.
    with open(os.path.join(folder, "result.json")) as f:
        result = json.load(f)
    json_area = {}
    for p in result["patches"]:
        json_area[p["class"]] = json_area.get(p["class"], 0) + p["area"]
    assert set(json_area) == set(stats["area"]), (json_area, stats["area"])
    for cls, area in json_area.items():
        page_share = stats["area"][cls] / sum(stats["area"].values())
        assert abs(page_share - area / sum(json_area.values())) < 0.01, (cls, page_share)
    rows = []
    counts = snapshot(args.blendseg, folder, FLAT, os.path.join(args.work, "segment.png"), rows)
    total = SIZE[0] * SIZE[1]
    assert (stats["width"], stats["height"]) == SIZE, stats
    projected = stats["projected_px"]
    assert len(projected) >= 2, f"expected planes and blends in view: {projected}"
    matched = 0
    for cls, expected_px in sorted(projected.items()):
        got = near(counts, stats["colours"][cls])
        matched += got
        expected, share = expected_px / total, got / total
        print(f"  {cls:9s} expected {100 * expected:5.1f} % of the picture, "
              f"found {100 * share:5.1f} %")
        assert abs(share - expected) <= 0.01 + 0.05 * expected, \
            f"{cls}: {100 * share:.2f} % of the pixels, projected {100 * expected:.2f} %"
    background = near(counts, BACKGROUND)
    other = total - matched - background
    print(f"  background {100 * background / total:.1f} %, other colours "
          f"{100 * other / total:.2f} %")
    assert other <= 0.01 * total, f"{other} pixels are neither a class colour nor background"

    # Clicking a face of each class colour tells that class, its patch and fit.
    patches = {p["id"]: p for p in result["patches"]}
    for cls in sorted(projected):
        xy = interior_pixel(rows, stats["colours"][cls])
        assert xy, f"no {cls} area of 7x7 pixels in the picture"
        info = picked_info(browser, os.path.join(folder, "view.html"),
                           f"{FLAT}&pick={xy[0]},{xy[1]}", args.work)
        print(f"  click at {xy}: " + info.replace("\n", " | "))
        m = re.match(r"face (\d+)\npatch (\d+)  (\w+)\n", info)
        assert m, f"no face info after a click at {xy}: {info!r}"
        face, patch = int(m.group(1)), int(m.group(2))
        assert m.group(3) == cls and patches[patch]["class"] == cls
        assert result["face_patch"][face] == patch
        assert "fit rms" in info and ("radius" in info) == (cls == "blend")


def test_edit(args, target, browser):
    part = os.path.join(args.work, "part.ply")
    folder = os.path.join(args.work, "edit")
    run([args.blendseg, "sample", part])
    run([args.blendseg, "edit", part, "--out", folder, "--scale", "1.6", "--html",
         "--server", target])
    html = os.path.join(folder, "view.html")
    pictures = {}
    # The before / after buttons, as a user clicks them.
    for state, press in (("before", "before"), ("after", "before,after")):
        fragment = f"{FLAT}&press={press}"
        stats = check_page(browser, html, fragment, args.work)
        pictures[state] = snapshot(args.blendseg, folder, fragment,
                                   os.path.join(args.work, f"edit-{state}.png"))
    total = SIZE[0] * SIZE[1]
    before, after = pictures["before"], pictures["after"]
    grey, plane, blend = stats["colours"]["source"], stats["colours"]["plane"], \
        stats["colours"]["blend"]
    print(f"  before: source grey {100 * near(before, grey) / total:.1f} %, zone "
          f"{100 * zone_pixels(before) / total:.1f} %, plane colour "
          f"{100 * near(before, plane) / total:.1f} %")
    print(f"  after:  plane {100 * near(after, plane) / total:.1f} %, zone "
          f"{100 * zone_pixels(after) / total:.1f} %, source grey "
          f"{100 * near(after, grey) / total:.1f} %")
    # Outside the zone both show the result's classes; the source's faces
    # that the edit replaced are grey (under the zone highlight).
    assert near(before, plane) > 0.02 * total and near(after, plane) > 0.02 * total
    assert near(after, grey) == 0
    assert zone_pixels(before) > 0.02 * total and zone_pixels(after) > 0.02 * total
    # Without the zone highlight, the blends show in their class colour.
    counts = snapshot(args.blendseg, folder, f"{FLAT}&press=zone",
                      os.path.join(args.work, "edit-after-nozone.png"))
    assert zone_pixels(counts) == 0 and near(counts, blend) > 0.02 * total
    counts = snapshot(args.blendseg, folder, f"{FLAT}&press=before,zone",
                      os.path.join(args.work, "edit-before-nozone.png"))
    print(f"  before without the zone highlight: source grey "
          f"{100 * near(counts, grey) / total:.1f} %")
    assert zone_pixels(counts) == 0 and near(counts, grey) > 0.05 * total
    differing = sum(abs(before.get(c, 0) - after.get(c, 0)) for c in set(before) | set(after))
    print(f"  before/after colour histograms differ by {100 * differing / (2 * total):.1f} %")
    assert differing > 0.1 * total


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("case", choices=["segment", "edit"])
    parser.add_argument("--blendseg", required=True)
    parser.add_argument("--server", required=True)
    parser.add_argument("--work", required=True)
    args = parser.parse_args()
    browser = find_browser()
    if not browser:
        skip("no headless browser: install chromium-headless-shell "
             "(bash deploy/install-deps.sh), or set BLENDSEG_BROWSER")
    three = os.environ.get("BLENDSEG_THREE_DIR", "/usr/share/javascript/three")
    if not os.path.isfile(os.path.join(three, "three.min.js")):
        skip(f"three.js is missing from {three}: install libjs-three (bash deploy/install-deps.sh)")
    shutil.rmtree(args.work, ignore_errors=True)
    os.makedirs(args.work)
    server, target = start_server(args.server, args.work)
    try:
        wait_healthy(args.blendseg, target)
        (test_segment if args.case == "segment" else test_edit)(args, target, browser)
    finally:
        server.terminate()
        server.wait(timeout=30)
    print("PASSED")


if __name__ == "__main__":
    main()
