# voxel-worldgen chunk meshes (wire format v2, standard layout: docs/wire-format.md) in Godot 3.
# Shows every CX_CY_CZ.vxwm in the folder VXW_CHUNKS (default res://chunks), coloured by the block colours
# of blocks.json there (the body of GET /v1/blocks) and shaded by the AO byte. With VXW_SCREENSHOT set, it
# saves one frame there as a PNG and quits.
extends Spatial

const HEADER_SIZE = 92
const STANDARD = 1
# Outward normal of each face id: POS_X, NEG_X, POS_Y, NEG_Y, POS_Z, NEG_Z.
const FACE_NORMALS = [
	Vector3(1, 0, 0), Vector3(-1, 0, 0), Vector3(0, 1, 0),
	Vector3(0, -1, 0), Vector3(0, 0, 1), Vector3(0, 0, -1),
]
const AO_BRIGHTNESS = [0.35, 0.6, 0.8, 1.0]  # AO level 0..3
const PASS_NAMES = ["opaque", "cutout", "translucent"]

var block_colors = {}  # block id -> Color


func _ready():
	var folder = OS.get_environment("VXW_CHUNKS")
	if folder == "":
		folder = "res://chunks"
	check_halves()
	load_block_colors(folder + "/blocks.json")
	var materials = make_materials()
	var names = []
	var dir = Directory.new()
	if dir.open(folder) != OK:
		push_error("cannot open " + folder)
		get_tree().quit(1)
		return
	dir.list_dir_begin(true, true)
	var entry = dir.get_next()
	while entry != "":
		if entry.ends_with(".vxwm"):
			names.append(entry)
		entry = dir.get_next()
	names.sort()
	for n in names:
		var file = File.new()
		file.open(folder + "/" + n, File.READ)
		var data = file.get_buffer(file.get_len())
		file.close()
		add_child(chunk_node(data, materials))
	add_view()
	var shot = OS.get_environment("VXW_SCREENSHOT")
	if shot != "":
		for i in range(3):
			yield(VisualServer, "frame_post_draw")
		var image = get_viewport().get_texture().get_data()
		image.flip_y()  # the viewport's texture is bottom-up
		image.save_png(shot)
		print("saved ", shot)
		get_tree().quit()


# IEEE-754 binary16 -> float: Godot 3 reads 8, 16, 32 and 64-bit numbers, no halves.
static func half_to_float(h):
	var s = -1.0 if h & 0x8000 else 1.0
	var e = (h >> 10) & 0x1f
	var m = h & 0x3ff
	if e == 0:
		return s * m * pow(2.0, -24.0)  # zero and subnormals
	if e == 31:
		return s * INF if m == 0 else NAN
	return s * (1.0 + m / 1024.0) * pow(2.0, e - 15.0)


func check_halves():
	var cases = [[0x0000, 0.0], [0x3c00, 1.0], [0xc000, -2.0], [0x5bf8, 255.0], [0x7bff, 65504.0],
		[0x3555, 0.333251953125], [0x0001, pow(2.0, -24.0)], [0x03ff, 1023.0 * pow(2.0, -24.0)], [0x7c00, INF]]
	for c in cases:
		if half_to_float(c[0]) != c[1]:
			push_error("half_to_float(%x) = %s, expected %s" % [c[0], half_to_float(c[0]), c[1]])
			return
	if not is_nan(half_to_float(0x7e00)):
		push_error("half_to_float(0x7e00) is not NaN")
		return
	print("half check ok")


func load_block_colors(path):
	var file = File.new()
	file.open(path, File.READ)
	var blocks = JSON.parse(file.get_as_text()).result
	file.close()
	for b in blocks:
		block_colors[int(b["id"])] = Color8(int(b["color"][0]), int(b["color"][1]), int(b["color"][2]))


func make_materials():
	var opaque = SpatialMaterial.new()
	opaque.vertex_color_use_as_albedo = true
	opaque.vertex_color_is_srgb = true
	var cutout = opaque.duplicate()  # leaves: alpha-tested (with a texture atlas, its alpha)
	cutout.params_use_alpha_scissor = true
	cutout.params_alpha_scissor_threshold = 0.5
	var translucent = opaque.duplicate()  # water, ice: blended, drawn after the others
	translucent.flags_transparent = true
	return [opaque, cutout, translucent]


# One MeshInstance per chunk; one ArrayMesh surface per non-empty sub-mesh.
func chunk_node(data, materials):
	var b = StreamPeerBuffer.new()  # little-endian by default, like the wire format
	b.data_array = data
	if data.size() < HEADER_SIZE or data.subarray(0, 3).get_string_from_ascii() != "VXWM":
		push_error("not a chunk mesh payload")
		return Spatial.new()
	b.seek(4)
	var version = b.get_u16()
	b.seek(12)
	var cx = b.get_32()
	var cy = b.get_32()
	var cz = b.get_32()
	var layout = b.get_u8()
	b.seek(27)
	var stride = b.get_u8()
	var total = b.get_u32()
	if version != 2 or layout != STANDARD or stride != 24 or total != data.size():
		push_error("expected a format 2 standard payload (?layout=standard)")
		return Spatial.new()
	var mesh = ArrayMesh.new()
	var report = "chunk %d,%d,%d" % [cx, cy, cz]
	var sums = []
	for p in range(3):
		b.seek(32 + 20 * p)
		var vc = b.get_u32()
		var ic = b.get_u32()
		var voff = b.get_u32()
		var ioff = b.get_u32()
		var isz = b.get_u8()
		report += " %d/%d" % [vc, ic]
		var sum = 0
		if vc == 0:  # an ArrayMesh surface cannot be empty
			sums.append(sum)
			continue
		var vertices = PoolVector3Array()
		var normals = PoolVector3Array()
		var uvs = PoolVector2Array()
		var colors = PoolColorArray()
		vertices.resize(vc)
		normals.resize(vc)
		uvs.resize(vc)
		colors.resize(vc)
		for i in range(vc):
			b.seek(voff + 24 * i)
			vertices[i] = Vector3(b.get_float(), b.get_float(), b.get_float())
			uvs[i] = Vector2(half_to_float(b.get_u16()), half_to_float(b.get_u16()))
			var block = int(half_to_float(b.get_u16()))
			var ao = int(half_to_float(b.get_u16()))
			var face = int(half_to_float(b.get_u16()))
			# the tile (next half) picks a texture-array layer; this example colours by block instead
			normals[i] = FACE_NORMALS[face]
			var level = (ao >> (2 * (i % 4))) & 3  # vertex 4q + i is corner i of its quad
			var color = block_colors.get(block, Color(1, 0, 1)) * AO_BRIGHTNESS[level]
			color.a = 0.7 if p == 2 else 1.0
			colors[i] = color
			sum += block + ao + face
		sums.append(sum)
		# Godot's front faces are clockwise, the wire format's counter-clockwise: reverse each triangle.
		var indices = PoolIntArray()
		indices.resize(ic)
		b.seek(ioff)
		for t in range(0, ic, 3):
			var i0 = b.get_u16() if isz == 2 else b.get_u32()
			var i1 = b.get_u16() if isz == 2 else b.get_u32()
			var i2 = b.get_u16() if isz == 2 else b.get_u32()
			indices[t] = i0
			indices[t + 1] = i2
			indices[t + 2] = i1
		var arrays = []
		arrays.resize(Mesh.ARRAY_MAX)
		arrays[Mesh.ARRAY_VERTEX] = vertices
		arrays[Mesh.ARRAY_NORMAL] = normals
		arrays[Mesh.ARRAY_TEX_UV] = uvs
		arrays[Mesh.ARRAY_COLOR] = colors
		arrays[Mesh.ARRAY_INDEX] = indices
		mesh.add_surface_from_arrays(Mesh.PRIMITIVE_TRIANGLES, arrays)
		mesh.surface_set_material(mesh.get_surface_count() - 1, materials[p])
		mesh.surface_set_name(mesh.get_surface_count() - 1, PASS_NAMES[p])
	print(report, " sums ", sums[0], " ", sums[1], " ", sums[2])
	var node = MeshInstance.new()
	node.mesh = mesh
	# Godot is right-handed with y up, like the wire format: x east, z south, positions as sent.
	node.translation = Vector3(32 * cx, 32 * cy, 32 * cz)
	return node


func add_view():
	var env = Environment.new()
	env.background_mode = Environment.BG_COLOR
	env.background_color = Color(0.59, 0.75, 0.92)
	env.ambient_light_color = Color(1, 1, 1)
	env.ambient_light_energy = 0.45
	var world_env = WorldEnvironment.new()
	world_env.environment = env
	add_child(world_env)
	var sun = DirectionalLight.new()
	sun.rotation_degrees = Vector3(-55, -35, 0)
	add_child(sun)
	var camera = Camera.new()
	camera.far = 500.0
	add_child(camera)
	# aimed at the middle of chunks (-2..0, 0, -1..1) of the test, x -64..32, z -32..64; north (-z) is up
	camera.look_at_from_position(Vector3(-16, 68, 88), Vector3(-16, 8, 14), Vector3.UP)
	camera.current = true
