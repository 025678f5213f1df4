"""Compare the converted ONNX BlazePose landmark model with the TFLite original.

usage: verify_blazepose.py MODEL.tflite MODEL.onnx PHOTO.jpg [x0,y0,side]

Runs both on the same 256x256 RGB crop (float in [0, 1]) of a real photo and prints the
maximum absolute difference for every output the ONNX model has (the pruned model keeps only
`Identity` and `Identity_1`); exits non-zero if the landmark or presence outputs
differ by more than 1e-2 (crop pixels) / 1e-4.
"""
import sys

import numpy as np
import onnxruntime as ort
import tensorflow as tf
from PIL import Image


def main() -> int:
    tfl, onx, photo = sys.argv[1:4]
    x0, y0, side = (int(v) for v in (sys.argv[4] if len(sys.argv) > 4 else "0,40,387").split(","))
    img = Image.open(photo).convert("RGB").crop((x0, y0, x0 + side, y0 + side))
    x = (np.asarray(img.resize((256, 256), Image.BILINEAR), dtype=np.float32) / 255.0)[None]

    interp = tf.lite.Interpreter(tfl)
    interp.allocate_tensors()
    interp.set_tensor(interp.get_input_details()[0]["index"], x)
    interp.invoke()
    ref = {d["name"]: interp.get_tensor(d["index"]) for d in interp.get_output_details()}

    sess = ort.InferenceSession(onx)
    print("onnx inputs:", [(i.name, i.shape) for i in sess.get_inputs()])
    names = [o.name for o in sess.get_outputs()]
    got = dict(zip(names, sess.run(None, {"input_1": x})))
    worst = {}
    for name in sorted(got):
        diff = float(np.abs(ref[name] - got[name]).max())
        worst[name] = diff
        print(f"{name}: shape {tuple(got[name].shape)} max|tflite-onnx| = {diff:.3g} "
              f"(tflite range {ref[name].min():.3g} .. {ref[name].max():.3g})")
    print(f"pose presence (Identity_1) = {float(got['Identity_1'].ravel()[0]):.4f}")
    ok = worst["Identity"] < 1e-2 and worst["Identity_1"] < 1e-4
    print("OK" if ok else "MISMATCH")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
