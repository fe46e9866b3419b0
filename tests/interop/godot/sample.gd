# Runs inside Godot 3.2 (godot3-server --path PROJECT -s sample.gd): loads the imported scene that
# res://request.json names, seeks its first animation to each requested time and writes, as JSON, every
# Spatial's global transform at each time and every MeshInstance surface's material, to the path it names.
# request.json: {"file": "scene.glb", "times": [0.0, 0.25], "out": "/abs/path/out.json", "prefix": "leaf_"}
extends SceneTree

func _initialize():
	var f = File.new()
	if f.open("res://request.json", File.READ) != OK:
		printerr("sample.gd: cannot read res://request.json")
		quit(2)
		return
	var req = parse_json(f.get_as_text())
	f.close()
	var packed = load("res://" + req["file"])
	if packed == null:
		printerr("sample.gd: cannot load res://" + req["file"])
		quit(2)
		return
	var scene = packed.instance()
	get_root().add_child(scene)
	var player = _find_player(scene)
	var spatials = []
	_collect(scene, req["prefix"], spatials)
	var out = {"nodes": {}, "materials": {}, "animations": [], "players": 0}
	for s in spatials:
		out["nodes"][s.name] = []
	if player != null:
		out["players"] = 1
		for a in player.get_animation_list():
			var anim = player.get_animation(a)
			var keys = 0
			for t in range(anim.get_track_count()):
				keys += anim.track_get_key_count(t)
			out["animations"].append({"name": a, "length": anim.length, "tracks": anim.get_track_count(),
				"keys": keys})
		player.play(player.get_animation_list()[0])
	for t in req["times"]:
		if player != null:
			player.seek(t, true)
		for s in spatials:
			out["nodes"][s.name].append(_matrix(s.global_transform))
	for s in spatials:
		if s is MeshInstance and s.mesh != null:
			var mats = []
			for i in range(s.mesh.get_surface_count()):
				var m = s.get_surface_material(i)
				if m == null:
					m = s.mesh.surface_get_material(i)
				mats.append(_material(m))
			out["materials"][s.name] = mats
	var w = File.new()
	w.open(req["out"], File.WRITE)
	w.store_string(to_json(out))
	w.close()
	quit(0)

func _init():
	call_deferred("_initialize")

func _find_player(node):
	if node is AnimationPlayer:
		return node
	for c in node.get_children():
		var p = _find_player(c)
		if p != null:
			return p
	return null

func _collect(node, prefix, into):
	if node is Spatial and node.name.begins_with(prefix):
		into.append(node)
	for c in node.get_children():
		_collect(c, prefix, into)

func _matrix(x):
	var b = x.basis
	var o = x.origin
	return [b.x.x, b.y.x, b.z.x, o.x, b.x.y, b.y.y, b.z.y, o.y, b.x.z, b.y.z, b.z.z, o.z, 0.0, 0.0, 0.0, 1.0]

func _material(m):
	if m == null:
		return null
	var d = {"class": m.get_class(), "name": m.resource_name}
	if m is SpatialMaterial:
		d["unshaded"] = m.flags_unshaded
		d["alpha_scissor"] = m.params_use_alpha_scissor
		d["alpha_scissor_threshold"] = m.params_alpha_scissor_threshold
		d["transparent"] = m.flags_transparent
		d["cull_mode"] = m.params_cull_mode
		d["metallic"] = m.metallic
		d["roughness"] = m.roughness
		d["specular"] = m.metallic_specular
		d["albedo_color"] = [m.albedo_color.r, m.albedo_color.g, m.albedo_color.b, m.albedo_color.a]
		d["emission_enabled"] = m.emission_enabled
		d["emission"] = [m.emission.r, m.emission.g, m.emission.b]
		d["emission_energy"] = m.emission_energy
		d["albedo_texture"] = _texture(m.albedo_texture)
		d["emission_texture"] = _texture(m.emission_texture)
	return d

func _texture(t):
	if t == null:
		return null
	return {"class": t.get_class(), "flags": t.flags, "repeat": (t.flags & Texture.FLAG_REPEAT) != 0,
		"width": t.get_width(), "height": t.get_height()}
