// view.js: the blendseg result viewer's page script (plain JS, three.js r111
// globals). Reads the embedded result.json and the binary mesh, draws the
// part shaded by class or patch, the blend trajectories, patch edges and,
// for an edit, the source mesh and the edit zone. Writes "ok ..." or
// "error: ..." into #status and per-class projected areas into #stats so
// that headless-browser tests can check the picture.
(function () {
  'use strict';
  var T0 = performance.now();
  var CLASS_COLOURS = {
    plane: [78, 121, 167], cylinder: [242, 142, 43], cone: [225, 87, 89],
    sphere: [118, 183, 178], torus: [89, 161, 79], blend: [237, 201, 72],
    freeform: [176, 122, 161], unspecified: [156, 156, 156]
  };
  var CLASS_ORDER = ['plane', 'cylinder', 'cone', 'sphere', 'torus', 'blend', 'freeform',
                     'unspecified'];
  var SOURCE_GREY = [170, 174, 180];
  var ZONE_COLOUR = 0xff2bd6;
  var TRAJ_COLOUR = 0xd01c1c;

  function $(id) { return document.getElementById(id); }
  function fail(message) {
    window.blendsegErrors.push(message);
    $('status').textContent = 'error: ' + window.blendsegErrors.join('; ');
  }
  // console.error / console.warn count as page errors for the tests.
  ['error', 'warn'].forEach(function (level) {
    var original = console[level];
    console[level] = function () {
      var parts = Array.prototype.map.call(arguments, String);
      fail('console.' + level + ': ' + parts.join(' '));
      original.apply(console, arguments);
    };
  });

  function options() {
    var o = {colour: 'class', light: '1', traj: '1', edges: '1', wire: '0', zone: '1',
             state: 'after', ui: '1'};
    location.hash.replace(/^#/, '').split('&').forEach(function (kv) {
      var p = kv.split('=');
      if (p[0]) o[p[0]] = p[1] === undefined ? '1' : p[1];
    });
    return o;
  }

  // PatchColor: the same colour per patch id as segmentation.ply
  // (client/segmentation_ply.cc).
  function patchColour(id) {
    var h = ((0.11 + id * 0.6180339887498949) % 1.0) * 6.0;
    var s = [0.70, 0.50, 0.85][id % 3], v = [0.95, 0.80, 0.65][Math.floor(id / 3) % 3];
    var sector = Math.floor(h) % 6, f = h - Math.floor(h);
    var p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
    var rgb = [[v, t, p], [q, v, p], [p, v, t], [p, q, v], [t, p, v], [v, p, q]][sector];
    return rgb.map(function (c) { return Math.round(Math.min(1, Math.max(0, c)) * 255); });
  }

  function decodeBase64(text) {
    var binary = atob(text.replace(/\s+/g, ''));
    var bytes = new Uint8Array(binary.length);
    for (var i = 0; i < binary.length; ++i) bytes[i] = binary.charCodeAt(i);
    return bytes.buffer;
  }

  // Splits the binary blob (little-endian float32 positions and uint32
  // corner indices of each mesh, for an edit the int32 face of the edited
  // mesh each source face still is, then uint8 zone flags) into typed arrays.
  function readMeshes(meta, buffer) {
    var offset = 0;
    function take(Type, count) {
      var a = new Type(buffer, offset, count);
      offset += count * Type.BYTES_PER_ELEMENT;
      return a;
    }
    function mesh(m) {
      return {nv: m.vertices, nf: m.faces, pos: take(Float32Array, 3 * m.vertices),
              idx: take(Uint32Array, 3 * m.faces)};
    }
    var after = mesh(meta.mesh);
    var before = meta.before ? mesh(meta.before) : null;
    if (before) before.same = take(Int32Array, before.nf);  // face of `after` or -1
    after.zone = meta.mesh.zone ? take(Uint8Array, after.nf) : null;
    if (before) before.zone = meta.before.zone ? take(Uint8Array, before.nf) : null;
    if (offset !== buffer.byteLength) throw new Error('mesh data has ' + buffer.byteLength +
        ' bytes, the header describes ' + offset);
    return {after: after, before: before};
  }

  function faceArea(m, f) {
    var p = m.pos, i = 3 * m.idx[3 * f], j = 3 * m.idx[3 * f + 1], k = 3 * m.idx[3 * f + 2];
    var ax = p[j] - p[i], ay = p[j + 1] - p[i + 1], az = p[j + 2] - p[i + 2];
    var bx = p[k] - p[i], by = p[k + 1] - p[i + 1], bz = p[k + 2] - p[i + 2];
    var cx = ay * bz - az * by, cy = az * bx - ax * bz, cz = ax * by - ay * bx;
    return 0.5 * Math.sqrt(cx * cx + cy * cy + cz * cz);
  }

  // Unindexed geometry (three vertices per face) so that colours are per
  // face; shared by the visible mesh, the zone overlay and the wireframe.
  function buildGeometry(m) {
    var pos = new Float32Array(9 * m.nf);
    for (var c = 0; c < 3 * m.nf; ++c) {
      var v = 3 * m.idx[c];
      pos[3 * c] = m.pos[v]; pos[3 * c + 1] = m.pos[v + 1]; pos[3 * c + 2] = m.pos[v + 2];
    }
    var g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    g.setAttribute('color', new THREE.BufferAttribute(new Uint8Array(9 * m.nf), 3, true));
    g.computeBoundingSphere();
    g.computeBoundingBox();
    return g;
  }

  function setFaceColours(g, nf, colourOf) {
    var col = g.getAttribute('color');
    var a = col.array;
    for (var f = 0; f < nf; ++f) {
      var rgb = colourOf(f);
      for (var k = 0; k < 3; ++k) {
        a[9 * f + 3 * k] = rgb[0]; a[9 * f + 3 * k + 1] = rgb[1]; a[9 * f + 3 * k + 2] = rgb[2];
      }
    }
    col.needsUpdate = true;
  }

  // Geometry of the flagged faces only (the edit zone overlay).
  function subsetGeometry(g, flags) {
    var src = g.getAttribute('position').array, n = 0, f;
    for (f = 0; f < flags.length; ++f) n += flags[f] ? 1 : 0;
    var pos = new Float32Array(9 * n), o = 0;
    for (f = 0; f < flags.length; ++f) {
      if (flags[f]) { pos.set(src.subarray(9 * f, 9 * f + 9), o); o += 9; }
    }
    var sub = new THREE.BufferGeometry();
    sub.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    return sub;
  }

  // Segments between faces of different patches (and open borders).
  function patchEdges(m, facePatch) {
    var seen = new Map(), out = [];
    for (var f = 0; f < m.nf; ++f) {
      for (var k = 0; k < 3; ++k) {
        var a = m.idx[3 * f + k], b = m.idx[3 * f + (k + 1) % 3];
        var key = a < b ? a * m.nv + b : b * m.nv + a;
        var other = seen.get(key);
        if (other === undefined) {
          seen.set(key, f);
        } else {
          if (facePatch[other] !== facePatch[f]) out.push(a, b);
          seen.delete(key);
        }
      }
    }
    seen.forEach(function (f, key) { out.push(Math.floor(key / m.nv), key % m.nv); });
    var pos = new Float32Array(3 * out.length);
    for (var i = 0; i < out.length; ++i) {
      pos[3 * i] = m.pos[3 * out[i]]; pos[3 * i + 1] = m.pos[3 * out[i] + 1];
      pos[3 * i + 2] = m.pos[3 * out[i] + 2];
    }
    var g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    return g;
  }

  function trajectoryGeometry(patches) {
    var pos = [];
    patches.forEach(function (p) {
      var pts = p.blend && p.blend.trajectory && p.blend.trajectory.points;
      if (!pts) return;
      for (var i = 0; i + 1 < pts.length; ++i) pos.push.apply(pos, pts[i].concat(pts[i + 1]));
    });
    var g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(pos), 3));
    return g;
  }

  function fmt(x) {
    if (x === null || x === undefined) return '-';
    if (typeof x === 'number') return Number(x.toPrecision(6)).toString();
    if (Array.isArray(x)) return '[' + x.map(fmt).join(', ') + ']';
    return String(x);
  }

  function patchText(p, face) {
    var lines = ['face ' + face, 'patch ' + p.id + '  ' + p['class']];
    if (p.params) {
      Object.keys(p.params).forEach(function (k) { lines.push('  ' + k + ' ' + fmt(p.params[k])); });
    }
    if (p.blend) {
      lines.push('  radius ' + fmt(p.blend.radius));
      var prof = p.blend.radius_profile;
      if (prof && prof.length <= 6) {
        lines.push('  profile t:r ' + prof.map(function (s) {
          return fmt(s[0]) + ':' + fmt(s[1]);
        }).join(' '));
      } else if (prof) {  // a dense profile: its range
        var rs = prof.map(function (s) { return s[1]; });
        lines.push('  profile ' + prof.length + ' samples, r ' + fmt(Math.min.apply(null, rs)) +
                   ' .. ' + fmt(Math.max.apply(null, rs)) + ' (start ' + fmt(rs[0]) + ', end ' +
                   fmt(rs[rs.length - 1]) + ')');
      }
      lines.push('  supports ' + fmt(p.blend.supports || []));
    }
    lines.push('area ' + fmt(p.area) + '  faces ' + fmt(p.faces));
    lines.push('fit rms ' + fmt(p.rms_error) + '  max ' + fmt(p.max_error));
    return lines.join('\n');
  }

  function buildLegend(result, areaByClass, totalArea) {
    var count = {};
    result.patches.forEach(function (p) { count[p['class']] = (count[p['class']] || 0) + 1; });
    var rows = ['<tr><th></th><th>class</th><th>patches</th><th>area</th></tr>'];
    CLASS_ORDER.forEach(function (c) {
      if (!count[c]) return;
      var rgb = CLASS_COLOURS[c];
      rows.push('<tr><td><span class="swatch" style="background:rgb(' + rgb.join(',') +
                ')"></span></td><td>' + c + '</td><td class="num">' + count[c] +
                '</td><td class="num">' + (100 * (areaByClass[c] || 0) / totalArea).toFixed(1) +
                ' %</td></tr>');
    });
    $('legend').innerHTML = rows.join('');
  }

  function buildEditTable(edit) {
    var rows = ['<tr><th>blend</th><th>old r</th><th>new r</th><th>supports</th></tr>'];
    (edit.blends || []).forEach(function (b) {
      rows.push('<tr><td>' + (b.patch_id === null ? 'new' : b.patch_id) + '</td><td class="num">' +
                fmt(b.old_radius) + '</td><td class="num">' + fmt(b.new_radius) + '</td><td>' +
                fmt(b.supports) + '</td></tr>');
    });
    $('edit-table').innerHTML = '<div style="margin-top:6px"><b>edit</b> ' +
        (edit.operation ? edit.operation.type : '') + '</div><table>' + rows.join('') +
        '</table>';
  }

  // Projected area per class of the front-facing faces, in pixels of the
  // canvas (no occlusion test: exact for convex parts); the tests compare it
  // with the screenshot.
  function projectedAreas(m, classOf, camera, width, height) {
    var v = new THREE.Vector3(), sx = new Float64Array(3), sy = new Float64Array(3);
    var mvp = new THREE.Matrix4().multiplyMatrices(camera.projectionMatrix,
                                                    camera.matrixWorldInverse);
    var out = {};
    for (var f = 0; f < m.nf; ++f) {
      for (var k = 0; k < 3; ++k) {
        var i = 3 * m.idx[3 * f + k];
        v.set(m.pos[i], m.pos[i + 1], m.pos[i + 2]).applyMatrix4(mvp);
        sx[k] = (v.x + 1) * 0.5 * width; sy[k] = (1 - v.y) * 0.5 * height;
      }
      // Counter-clockwise in GL (y up) is clockwise with y down: front face.
      var a = -0.5 * ((sx[1] - sx[0]) * (sy[2] - sy[0]) - (sx[2] - sx[0]) * (sy[1] - sy[0]));
      if (a > 0) out[classOf(f)] = (out[classOf(f)] || 0) + a;
    }
    return out;
  }

  function main() {
    var opt = options();
    var result = JSON.parse($('result-json').textContent);
    var meta = JSON.parse($('mesh-meta').textContent);
    var meshes = readMeshes(meta, decodeBase64($('mesh-data').textContent));
    var after = meshes.after, before = meshes.before;
    var facePatch = result.face_patch;
    if (!facePatch || facePatch.length !== after.nf) {
      throw new Error('result.json has ' + (facePatch ? facePatch.length : 0) +
                      ' face labels for ' + after.nf + ' faces');
    }
    var patchById = new Map();
    result.patches.forEach(function (p) { patchById.set(p.id, p); });
    function classOf(f) {
      var p = patchById.get(facePatch[f]);
      return p && CLASS_COLOURS[p['class']] ? p['class'] : 'unspecified';
    }
    var areaByClass = {}, totalArea = 0;
    for (var f = 0; f < after.nf; ++f) {
      var a = faceArea(after, f), c = classOf(f);
      areaByClass[c] = (areaByClass[c] || 0) + a;
      totalArea += a;
    }

    $('title').textContent = meta.title;
    $('summary').textContent = after.nf + ' faces, ' + after.nv + ' vertices, ' +
        result.patches.length + ' patches';
    buildLegend(result, areaByClass, totalArea);
    if (result.edit) buildEditTable(result.edit);
    if (opt.ui === '0') { $('side').classList.add('hidden'); $('info').classList.add('hidden'); }

    var container = $('view');
    var renderer = new THREE.WebGLRenderer({antialias: opt.ui !== '0',
                                            preserveDrawingBuffer: true});
    renderer.setPixelRatio(window.devicePixelRatio || 1);
    renderer.setSize(container.clientWidth, container.clientHeight);
    renderer.setClearColor(0x1d2126);
    container.appendChild(renderer.domElement);

    var scene = new THREE.Scene();
    scene.add(new THREE.AmbientLight(0xffffff, 0.55));
    var camera = new THREE.PerspectiveCamera(35, container.clientWidth / container.clientHeight,
                                             0.01, 1000);
    camera.up.set(0, 0, 1);
    var headLight = new THREE.DirectionalLight(0xffffff, 0.5);
    camera.add(headLight);
    headLight.position.set(0.3, 0.6, 1);
    scene.add(camera);

    var lit = new THREE.MeshPhongMaterial({vertexColors: THREE.VertexColors, flatShading: true,
                                           shininess: 0, specular: 0x000000,
                                           polygonOffset: true, polygonOffsetFactor: 1,
                                           polygonOffsetUnits: 1});
    var flat = new THREE.MeshBasicMaterial({vertexColors: THREE.VertexColors,
                                            polygonOffset: true, polygonOffsetFactor: 1,
                                            polygonOffsetUnits: 1});
    var afterGeometry = buildGeometry(after);
    var afterMesh = new THREE.Mesh(afterGeometry, lit);
    scene.add(afterMesh);
    var beforeMesh = null, beforeZone = null, afterZone = null;
    var zoneMaterial = new THREE.MeshBasicMaterial({color: ZONE_COLOUR, transparent: true,
                                                    opacity: 0.45, depthWrite: false});
    if (after.zone) {
      afterZone = new THREE.Mesh(subsetGeometry(afterGeometry, after.zone), zoneMaterial);
      scene.add(afterZone);
    }
    if (before) {
      var beforeGeometry = buildGeometry(before);

      beforeMesh = new THREE.Mesh(beforeGeometry, lit);
      scene.add(beforeMesh);
      if (before.zone) {
        beforeZone = new THREE.Mesh(subsetGeometry(beforeGeometry, before.zone), zoneMaterial);
        scene.add(beforeZone);
      }
      $('edit-controls').classList.remove('hidden');
    }
    var edgeLines = null, wireMesh = null;
    var trajLines = new THREE.LineSegments(trajectoryGeometry(result.patches),
        new THREE.LineBasicMaterial({color: TRAJ_COLOUR, depthTest: false}));
    trajLines.renderOrder = 2;  // drawn through the surface: the ball centres lie inside
    scene.add(trajLines);

    var state = {colour: opt.colour, light: opt.light !== '0', traj: opt.traj !== '0',
                 edges: opt.edges !== '0', wire: opt.wire === '1', zone: opt.zone !== '0',
                 showBefore: opt.state === 'before' && !!before};
    function recolour() {
      var colourOf = state.colour === 'patch'
          ? function (f) { return patchColour(facePatch[f]); }
          : function (f) { return CLASS_COLOURS[classOf(f)]; };
      setFaceColours(afterGeometry, after.nf, colourOf);
      // The source mesh: kept faces as in the result, replaced ones grey.
      if (beforeMesh) {
        setFaceColours(beforeMesh.geometry, before.nf, function (f) {
          return before.same[f] >= 0 ? colourOf(before.same[f]) : SOURCE_GREY;
        });
      }
    }
    recolour();

    var controls = new THREE.OrbitControls(camera, renderer.domElement);
    controls.screenSpacePanning = true;
    controls.addEventListener('change', render);
    function fit() {
      var s = afterGeometry.boundingSphere;
      var dir = new THREE.Vector3(1.0, -1.35, 0.95).normalize();
      var dist = s.radius / Math.sin(camera.fov / 2 * Math.PI / 180) /
                 Math.min(1, camera.aspect) * 1.05;
      camera.near = dist / 100; camera.far = dist * 10;
      camera.position.copy(s.center).addScaledVector(dir, dist);
      controls.target.copy(s.center);
      camera.updateProjectionMatrix();
      controls.update();
    }

    function apply() {
      var showAfter = !state.showBefore;
      afterMesh.visible = showAfter;
      afterMesh.material = state.light ? lit : flat;
      if (beforeMesh) { beforeMesh.visible = !showAfter; beforeMesh.material = afterMesh.material; }
      if (afterZone) afterZone.visible = showAfter && state.zone;
      if (beforeZone) beforeZone.visible = !showAfter && state.zone;
      trajLines.visible = state.traj && showAfter;
      if (state.edges && !edgeLines) {
        edgeLines = new THREE.LineSegments(patchEdges(after, facePatch),
            new THREE.LineBasicMaterial({color: 0x111111}));
        scene.add(edgeLines);
      }
      if (edgeLines) edgeLines.visible = state.edges && showAfter;
      if (state.wire && !wireMesh) {
        wireMesh = new THREE.Mesh(afterGeometry, new THREE.MeshBasicMaterial(
            {color: 0x000000, wireframe: true, transparent: true, opacity: 0.25}));
        scene.add(wireMesh);
      }
      if (wireMesh) wireMesh.visible = state.wire && showAfter;
      $('by-class').className = state.colour === 'class' ? 'on' : '';
      $('by-patch').className = state.colour === 'patch' ? 'on' : '';
      $('before').className = state.showBefore ? 'on' : '';
      $('after').className = state.showBefore ? '' : 'on';
      ['traj', 'edges', 'wire', 'light', 'zone'].forEach(function (k) { $(k).checked = state[k]; });
      render();
    }
    function render() { renderer.render(scene, camera); }

    function toggle(key) { return function () { state[key] = $(key).checked; apply(); }; }
    ['traj', 'edges', 'wire', 'light', 'zone'].forEach(function (k) {
      $(k).addEventListener('change', toggle(k));
    });
    $('by-class').onclick = function () { state.colour = 'class'; recolour(); apply(); };
    $('by-patch').onclick = function () { state.colour = 'patch'; recolour(); apply(); };
    $('before').onclick = function () { state.showBefore = true; apply(); };
    $('after').onclick = function () { state.showBefore = false; apply(); };
    $('fit').onclick = function () { fit(); render(); };
    window.addEventListener('keydown', function (e) {
      if (e.key === 'f' || e.key === 'F') { fit(); render(); }
    });
    window.addEventListener('resize', function () {
      camera.aspect = container.clientWidth / container.clientHeight;
      camera.updateProjectionMatrix();
      renderer.setSize(container.clientWidth, container.clientHeight);
      render();
    });
    var pick = setupPicking(renderer, camera, function () {
      return state.showBefore ? {mesh: beforeMesh, m: before} : {mesh: afterMesh, m: after};
    }, function (f, m) {
      if (m === after) return patchText(patchById.get(facePatch[f]) || {id: facePatch[f]}, f);
      var kept = m.same[f];
      return 'source face ' + f + (kept >= 0
          ? ', kept as face ' + kept + '\n' + patchText(patchById.get(facePatch[kept]) ||
                                                        {id: facePatch[kept]}, kept)
          : '\nreplaced by the edit' + (m.zone && m.zone[f] ? ' (edit zone)' : ''));
    });

    fit();
    apply();
    // #press=ID,ID: click these buttons / checkboxes in turn (for the tests).
    (opt.press || '').split(',').forEach(function (id) { if (id && $(id)) $(id).click(); });
    if (opt.pick) {  // #pick=X,Y: as a click there (for the tests)
      var xy = opt.pick.split(',').map(Number);
      pick(xy[0], xy[1]);
    }
    var width = renderer.domElement.width, height = renderer.domElement.height;
    var shown = state.showBefore ? before : after;
    var proj = projectedAreas(shown, state.showBefore ? function (f) {
      return before.same[f] >= 0 ? classOf(before.same[f]) : 'source';
    } : classOf,
                              camera, width, height);
    var colours = {};
    CLASS_ORDER.forEach(function (c) { colours[c] = CLASS_COLOURS[c]; });
    colours.source = SOURCE_GREY;
    $('stats').textContent = JSON.stringify({width: width, height: height, projected_px: proj,
                                             colours: colours, area: areaByClass,
                                             faces: after.nf});
    if (window.blendsegErrors.length === 0) {
      $('status').textContent = 'ok load_ms=' + Math.round(performance.now()) + ' script_ms=' +
          Math.round(performance.now() - T0) + ' faces=' + after.nf;
    }
  }

  // Hover / click: a GPU pick pass of the mesh with the face index as
  // colour, one pixel under the pointer (setViewOffset), so it stays fast at
  // millions of faces.
  function setupPicking(renderer, camera, current, describe) {
    var target = new THREE.WebGLRenderTarget(1, 1);
    var pickScene = new THREE.Scene(), pickMeshes = new Map(), pinned = false, pending = null;
    var material = new THREE.MeshBasicMaterial({vertexColors: THREE.VertexColors});
    function pickMeshFor(mesh, m) {
      if (!pickMeshes.has(mesh)) {
        var ids = new Uint8Array(9 * m.nf);
        for (var f = 0; f < m.nf; ++f) {
          var id = f + 1;
          for (var k = 0; k < 3; ++k) {
            ids[9 * f + 3 * k] = id & 255; ids[9 * f + 3 * k + 1] = (id >> 8) & 255;
            ids[9 * f + 3 * k + 2] = (id >> 16) & 255;
          }
        }
        var g = new THREE.BufferGeometry();
        g.setAttribute('position', mesh.geometry.getAttribute('position'));
        g.setAttribute('color', new THREE.BufferAttribute(ids, 3, true));
        pickMeshes.set(mesh, new THREE.Mesh(g, material));
      }
      return pickMeshes.get(mesh);
    }
    function pick(x, y) {
      var c = current(), canvas = renderer.domElement, pixel = new Uint8Array(4);
      var pm = pickMeshFor(c.mesh, c.m);
      pickScene.children.slice().forEach(function (o) { pickScene.remove(o); });
      pickScene.add(pm);
      var ratio = renderer.getPixelRatio();
      camera.setViewOffset(canvas.width, canvas.height, Math.floor(x * ratio),
                           Math.floor(y * ratio), 1, 1);
      renderer.setRenderTarget(target);
      renderer.setClearColor(0x000000);
      renderer.render(pickScene, camera);
      renderer.readRenderTargetPixels(target, 0, 0, 1, 1, pixel);
      renderer.setRenderTarget(null);
      renderer.setClearColor(0x1d2126);
      camera.clearViewOffset();
      var face = pixel[0] + 256 * pixel[1] + 65536 * pixel[2] - 1;
      $('info').textContent = face >= 0 && face < c.m.nf ? describe(face, c.m) : '';
    }
    var canvas = renderer.domElement;
    canvas.addEventListener('pointermove', function (e) {
      if (pinned || e.buttons) return;
      if (pending) clearTimeout(pending);
      pending = setTimeout(function () { pick(e.offsetX, e.offsetY); }, 60);
    });
    var down = null;
    canvas.addEventListener('pointerdown', function (e) { down = [e.offsetX, e.offsetY]; });
    canvas.addEventListener('pointerup', function (e) {
      if (!down || Math.abs(e.offsetX - down[0]) + Math.abs(e.offsetY - down[1]) > 3) return;
      pick(e.offsetX, e.offsetY);
      pinned = $('info').textContent !== '';  // click pins the info; click outside unpins
    });
    // A pick from the page's #pick option is pinned like a click.
    return function (x, y) { pick(x, y); pinned = $('info').textContent !== ''; };
  }

  try {
    main();
  } catch (e) {
    fail(String(e && e.stack ? e.stack : e));
  }
})();
