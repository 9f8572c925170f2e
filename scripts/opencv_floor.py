"""A floor for the crown pipeline's cost on this machine: part of the thesis's stages in
OpenCV's C++ (SIMD, one thread), on the bench's 5000 x 5000 image. Not the canopus pipeline
(no GWDT, dynamic test, merge or classifier): only stages every version of it must run.

    python -m venv /tmp/cv && /tmp/cv/bin/pip install opencv-python-headless numpy tifffile imagecodecs
    canopus-bench crowns --keep /tmp/crownbench   # writes /tmp/crownbench/tiled_5000.tif
    /tmp/cv/bin/python scripts/opencv_floor.py /tmp/crownbench/tiled_5000.tif

Sum the "(cv2" lines for the OpenCV-only figure quoted in README.md."""
import sys, time
import cv2, numpy as np, tifffile
cv2.setNumThreads(1)
path = sys.argv[1]
t = {}
t0 = time.perf_counter(); img = tifffile.imread(path, maxworkers=1); t["read (tifffile, deflate)"] = time.perf_counter() - t0
rgb = img[..., :3]
t0 = time.perf_counter()
r, g, b = [rgb[..., k].astype(np.float32) for k in range(3)]
mask = (g - 0.5 * r - 0.5 * b) > 13.0
t["green index + mask (numpy)"] = time.perf_counter() - t0
t0 = time.perf_counter(); grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY); t["grey (cv2)"] = time.perf_counter() - t0
t0 = time.perf_counter(); bl = cv2.GaussianBlur(grey.astype(np.float32) * mask, (0, 0), 2.0); t["gaussian blur sigma 2 px (cv2, f32)"] = time.perf_counter() - t0
t0 = time.perf_counter(); binary = ((bl > 0.5 * 255) | mask).astype(np.uint8); t["binary"] = time.perf_counter() - t0
t0 = time.perf_counter(); n, lab = cv2.connectedComponents(binary, connectivity=8); t["connected components (cv2)"] = time.perf_counter() - t0
t0 = time.perf_counter(); dist = cv2.distanceTransform(binary, cv2.DIST_L2, cv2.DIST_MASK_PRECISE); t["exact EDT (cv2)"] = time.perf_counter() - t0
t0 = time.perf_counter()
k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (15, 15))
peaks = (dist >= cv2.dilate(dist, k)) & (dist > 3)
nm, markers = cv2.connectedComponents(peaks.astype(np.uint8))
t["maxima by 15 px dilation + labels (cv2)"] = time.perf_counter() - t0
t0 = time.perf_counter()
d8 = cv2.normalize(dist, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
m32 = markers.astype(np.int32); m32[binary == 0] = nm + 1
cv2.watershed(cv2.merge([255 - d8] * 3), m32)
t["watershed (cv2, Meyer flood)"] = time.perf_counter() - t0
tot = sum(t.values())
for k_, v in t.items():
    print(f"{k_:<42} {v*1e3:8.1f} ms")
print(f"{'all':<42} {tot*1e3:8.1f} ms  ({tot/25e6*1e9:.1f} ns/px)  maxima {nm-1}")
