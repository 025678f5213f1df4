#!/usr/bin/env python3
"""Caffe (prototxt + caffemodel) -> ONNX for the OpenPose BODY_25 network, without Caffe.

The layer set of OpenPose's pose networks is small, so this converter maps it directly with the
`onnx` package instead of going through Caffe's Python bindings (which are not installable from
a package registry):

    Convolution -> Conv, ReLU -> Relu / LeakyRelu, PReLU -> PRelu, Pooling -> MaxPool /
    AveragePool (Caffe's ceil rounding), Concat -> Concat.

Any other layer type is an error naming the layer. The caffemodel is read with a small
protobuf wire-format decoder that knows the few fields of Caffe's `NetParameter`,
`LayerParameter` and `BlobProto` it needs (field numbers from Caffe's public `caffe.proto`),
so neither Caffe nor `protoc` is required. Sub-commands:

    convert  PROTOTXT CAFFEMODEL OUT.onnx   the real conversion
    random   PROTOTXT OUT.caffemodel [SEED]  a caffemodel with random weights for PROTOTXT
                                             (He-normal convolutions, random PReLU slopes),
                                             to validate the conversion without the licensed
                                             weights
"""
import struct
import sys

import numpy as np

# --------------------------------------------------------------------------------------------
# prototxt (protobuf text format) -> nested dicts; every key maps to a list of values


def parse_prototxt(text):
    tokens = []
    for line in text.splitlines():
        line = line.split("#", 1)[0]
        i = 0
        while i < len(line):
            c = line[i]
            if c.isspace():
                i += 1
            elif c in "{}:":
                tokens.append(c)
                i += 1
            elif c == '"':
                j = line.index('"', i + 1)
                tokens.append(("str", line[i + 1:j]))
                i = j + 1
            else:
                j = i
                while j < len(line) and not line[j].isspace() and line[j] not in '{}:"':
                    j += 1
                tokens.append(line[i:j])
                i = j
    pos = 0

    def block():
        nonlocal pos
        out = {}
        while pos < len(tokens) and tokens[pos] != "}":
            key = tokens[pos]
            pos += 1
            if tokens[pos] == ":":
                pos += 1
            if tokens[pos] == "{":
                pos += 1
                value = block()
                if tokens[pos] != "}":
                    raise ValueError(f"prototxt: unbalanced braces after {key}")
                pos += 1
            else:
                value = tokens[pos]
                value = value[1] if isinstance(value, tuple) else value
                pos += 1
            out.setdefault(key, []).append(value)
        return out

    net = block()
    if pos != len(tokens):
        raise ValueError("prototxt: unexpected '}'")
    return net


def one(d, key, default=None, cast=str):
    v = d.get(key)
    return cast(v[0]) if v else default


# --------------------------------------------------------------------------------------------
# protobuf wire format (only what Caffe's NetParameter needs)


def read_varint(buf, pos):
    result = shift = 0
    while True:
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if b < 0x80:
            return result, pos
        shift += 7


def fields(buf):
    """Yields (field number, wire type, value) for one message; value is bytes for wire type 2."""
    pos = 0
    while pos < len(buf):
        key, pos = read_varint(buf, pos)
        num, wt = key >> 3, key & 7
        if wt == 0:
            val, pos = read_varint(buf, pos)
        elif wt == 1:
            val = buf[pos:pos + 8]
            pos += 8
        elif wt == 2:
            n, pos = read_varint(buf, pos)
            val = buf[pos:pos + n]
            pos += n
        elif wt == 5:
            val = buf[pos:pos + 4]
            pos += 4
        else:
            raise ValueError(f"caffemodel: unsupported wire type {wt}")
        yield num, wt, val


def read_blob(buf):
    shape, legacy, data = None, {}, []
    for num, wt, val in fields(buf):
        if num == 7:  # BlobShape
            dims = []
            for n2, w2, v2 in fields(val):
                if n2 == 1 and w2 == 2:  # packed int64
                    p = 0
                    while p < len(v2):
                        d, p = read_varint(v2, p)
                        dims.append(d)
                elif n2 == 1:
                    dims.append(v2)
            shape = dims
        elif num == 5 and wt == 2:  # packed float data
            data.append(np.frombuffer(val, dtype="<f4"))
        elif num == 5 and wt == 5:  # unpacked float
            data.append(np.frombuffer(val, dtype="<f4"))
        elif num in (1, 2, 3, 4) and wt == 0:
            legacy[num] = val
    if shape is None:
        shape = [legacy.get(k, 1) for k in (1, 2, 3, 4)]
    arr = np.concatenate(data) if data else np.zeros(0, np.float32)
    if arr.size != int(np.prod(shape)):
        raise ValueError(f"caffemodel: blob of shape {shape} holds {arr.size} values")
    return arr.reshape(shape).astype(np.float32)


def read_caffemodel(path):
    with open(path, "rb") as f:
        buf = f.read()
    layers = {}
    for num, wt, val in fields(buf):
        if num == 2 and wt == 2:
            raise ValueError(f"{path}: V1 'layers' format is not supported (upgrade it first)")
        if num != 100 or wt != 2:
            continue
        name, blobs = None, []
        for n2, w2, v2 in fields(val):
            if n2 == 1:
                name = v2.decode()
            elif n2 == 7:
                blobs.append(read_blob(v2))
        layers[name] = blobs
    return layers


def varint(n):
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        out.append(b | (0x80 if n else 0))
        if not n:
            return bytes(out)


def field_bytes(num, payload):
    return varint((num << 3) | 2) + varint(len(payload)) + payload


def write_caffemodel(path, layers):
    """layers: list of (name, type, [np.ndarray]) in network order."""
    with open(path, "wb") as f:
        for name, kind, blobs in layers:
            msg = field_bytes(1, name.encode()) + field_bytes(2, kind.encode())
            for b in blobs:
                dims = b"".join(varint(d) for d in b.shape)
                blob = field_bytes(7, field_bytes(1, dims))
                blob += field_bytes(5, np.ascontiguousarray(b, dtype="<f4").tobytes())
                msg += field_bytes(7, blob)
            f.write(field_bytes(100, msg))


# --------------------------------------------------------------------------------------------
# shape bookkeeping shared by `random` and `convert`


def conv_geometry(layer):
    p = layer.get("convolution_param", [{}])[0]
    k = one(p, "kernel_size", None, int)
    kh = one(p, "kernel_h", k, int)
    kw = one(p, "kernel_w", k, int)
    pad = one(p, "pad", 0, int)
    s = one(p, "stride", 1, int)
    return {
        "num_output": one(p, "num_output", None, int),
        "kernel": (kh, kw),
        "pad": (one(p, "pad_h", pad, int), one(p, "pad_w", pad, int)),
        "stride": (one(p, "stride_h", s, int), one(p, "stride_w", s, int)),
        "dilation": one(p, "dilation", 1, int),
        "group": one(p, "group", 1, int),
        "bias": one(p, "bias_term", "true") == "true",
    }


def input_channels(net):
    dims = [int(x) for x in net.get("input_dim", [])]
    if not dims and "input_shape" in net:
        dims = [int(x) for x in net["input_shape"][0]["dim"]]
    if len(dims) != 4:
        raise ValueError("prototxt: expected one 4-D input (input_dim x4 or input_shape)")
    return net["input"][0], dims


def walk_channels(net):
    """Yields (layer, in_channels) with the channel count of each layer's first bottom."""
    name, dims = input_channels(net)
    channels = {name: dims[1]}
    for layer in net.get("layer", []):
        kind = one(layer, "type")
        bottoms = layer.get("bottom", [])
        cin = channels[bottoms[0]] if bottoms else None
        yield layer, cin
        top = layer["top"][0]
        if kind == "Convolution":
            channels[top] = conv_geometry(layer)["num_output"]
        elif kind == "Concat":
            channels[top] = sum(channels[b] for b in bottoms)
        else:
            channels[top] = cin


# --------------------------------------------------------------------------------------------


def random_caffemodel(prototxt, out, seed=0):
    net = parse_prototxt(open(prototxt).read())
    rng = np.random.default_rng(seed)
    layers = []
    for layer, cin in walk_channels(net):
        kind, name = one(layer, "type"), one(layer, "name")
        if kind == "Convolution":
            g = conv_geometry(layer)
            fan_in = cin // g["group"] * g["kernel"][0] * g["kernel"][1]
            w = rng.standard_normal((g["num_output"], cin // g["group"], *g["kernel"]))
            w *= np.sqrt(2.0 / fan_in)
            blobs = [w.astype(np.float32)]
            if g["bias"]:
                blobs.append(rng.uniform(-0.1, 0.1, g["num_output"]).astype(np.float32))
            layers.append((name, kind, blobs))
        elif kind == "PReLU":
            layers.append((name, kind, [rng.uniform(0.0, 0.5, cin).astype(np.float32)]))
    write_caffemodel(out, layers)


def convert(prototxt, caffemodel, out):
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    net = parse_prototxt(open(prototxt).read())
    weights = read_caffemodel(caffemodel)
    in_name, dims = input_channels(net)
    nodes, inits = [], []
    latest = {in_name: in_name}  # Caffe blob -> current ONNX tensor (in-place layers rename)
    counter = {}

    def fresh(blob):
        counter[blob] = counter.get(blob, 0) + 1
        return blob if counter[blob] == 1 else f"{blob}__{counter[blob]}"

    def blobs_of(name, kind, n):
        b = weights.get(name)
        if b is None or len(b) < n:
            raise ValueError(f"caffemodel has no weights for {kind} layer {name!r}")
        return b

    last_top = None
    for layer, cin in walk_channels(net):
        kind, name = one(layer, "type"), one(layer, "name")
        inputs = [latest[b] for b in layer.get("bottom", [])]
        top = layer["top"][0]
        out_name = fresh(top)
        if kind == "Convolution":
            g = conv_geometry(layer)
            b = blobs_of(name, kind, 2 if g["bias"] else 1)
            w = b[0].reshape(g["num_output"], cin // g["group"], *g["kernel"])
            inits.append(numpy_helper.from_array(w, f"{name}.weight"))
            ins = [inputs[0], f"{name}.weight"]
            if g["bias"]:
                inits.append(numpy_helper.from_array(b[1].reshape(-1), f"{name}.bias"))
                ins.append(f"{name}.bias")
            ph, pw = g["pad"]
            nodes.append(helper.make_node(
                "Conv", ins, [out_name], name=name, kernel_shape=list(g["kernel"]),
                pads=[ph, pw, ph, pw], strides=list(g["stride"]),
                dilations=[g["dilation"]] * 2, group=g["group"]))
        elif kind == "ReLU":
            p = layer.get("relu_param", [{}])[0]
            slope = one(p, "negative_slope", 0.0, float)
            if slope:
                nodes.append(helper.make_node("LeakyRelu", inputs, [out_name], name=name,
                                              alpha=slope))
            else:
                nodes.append(helper.make_node("Relu", inputs, [out_name], name=name))
        elif kind == "PReLU":
            slope = blobs_of(name, kind, 1)[0].reshape(-1)
            slope = slope.reshape(-1, 1, 1) if slope.size > 1 else slope.reshape(1)
            inits.append(numpy_helper.from_array(slope.astype(np.float32), f"{name}.slope"))
            nodes.append(helper.make_node("PRelu", [inputs[0], f"{name}.slope"], [out_name],
                                          name=name))
        elif kind == "Pooling":
            p = layer.get("pooling_param", [{}])[0]
            k = one(p, "kernel_size", None, int)
            s = one(p, "stride", 1, int)
            pad = one(p, "pad", 0, int)
            if pad:
                raise ValueError(f"Pooling layer {name!r}: padded pooling is not supported")
            op = {"MAX": "MaxPool", "AVE": "AveragePool"}.get(one(p, "pool", "MAX"))
            if op is None:
                raise ValueError(f"Pooling layer {name!r}: unsupported pool method")
            nodes.append(helper.make_node(op, inputs, [out_name], name=name,
                                          kernel_shape=[k, k], strides=[s, s], ceil_mode=1))
        elif kind == "Concat":
            p = layer.get("concat_param", [{}])[0]
            nodes.append(helper.make_node("Concat", inputs, [out_name], name=name,
                                          axis=one(p, "axis", 1, int)))
        else:
            raise ValueError(f"layer {name!r}: unsupported Caffe layer type {kind!r}")
        latest[top] = out_name
        last_top = out_name

    graph = helper.make_graph(
        nodes, "openpose_body25",
        [helper.make_tensor_value_info(in_name, TensorProto.FLOAT,
                                       [1, dims[1], "height", "width"])],
        [helper.make_tensor_value_info(last_top, TensorProto.FLOAT,
                                       [1, None, None, None])],
        initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)],
                              producer_name="manipulens caffe_to_onnx")
    model.ir_version = 7
    onnx.checker.check_model(model)
    onnx.save(model, out)
    print(f"wrote {out}: {len(nodes)} nodes, output {last_top!r}")


def main(argv):
    try:
        if len(argv) == 4 and argv[0] == "convert":
            convert(*argv[1:])
        elif len(argv) in (3, 4) and argv[0] == "random":
            random_caffemodel(argv[1], argv[2], int(argv[3]) if len(argv) == 4 else 0)
        else:
            sys.stderr.write(__doc__)
            return 2
    except (ValueError, KeyError, OSError, struct.error) as e:
        sys.stderr.write(f"caffe_to_onnx: {e}\n")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
