# Vision: the detector (C++17 OpenCV DNN behind vision/detector.h), duet-detector,
# duet-export-dataset, training/eval/bench targets. The renderer, the dataset export
# and the CAMERA codecs come from the render module ($(LIB_RENDER), $(RENDER_LDLIBS):
# src/render/module.mk, read before this fragment); nothing here builds sim/ files.
# vision/ sees src/, the generated headers and its own folder (vision/tools/ includes
# "detector.h"), never sim/ or test/.
$(B)/obj/vision/%.o: INC = -Isrc -Ivision $(GEN_INC)

BINS += $(B)/bin/duet-export-dataset
$(B)/bin/duet-export-dataset: $(call objs_of,vision/tools/export_dataset_main.c) $(LIB_RENDER) $(C_LIBS)
	$(link)
$(B)/bin/duet-export-dataset: EXTRA_LDLIBS += $(RENDER_LDLIBS)

# ---------------------------------------------------------------------------
# Detector library (C++17 + OpenCV 4.6) and duet-detector.
OPENCV_CFLAGS = $(shell pkg-config --cflags opencv4 2>/dev/null)
VISION_LDLIBS := -lopencv_aruco -lopencv_calib3d -lopencv_dnn -lopencv_imgcodecs -lopencv_videoio -lopencv_imgproc \
                 -lopencv_core
# calib_solve.cpp / calib_plan.c: duet-calibrate's maths (vision/calib.h, calib_plan.h).
VISION_SRCS   := vision/detector.cpp vision/vgeom.c vision/imgcodec.cpp vision/pipeline.cpp vision/source.cpp \
                 vision/calib_solve.cpp vision/calib_plan.c
LIB_VISION    := $(B)/lib/libduet_vision.a
$(LIB_VISION): $(call objs_of,$(VISION_SRCS))
$(call objs_of,$(filter %.cpp,$(VISION_SRCS)) vision/detector_main.cpp): EXTRA_CXXFLAGS += $(OPENCV_CFLAGS)

BINS += $(B)/bin/duet-detector
$(B)/bin/duet-detector: $(call objs_of,vision/detector_main.cpp) $(LIB_VISION) $(C_LIBS)
	$(link)
$(B)/bin/duet-detector: LINKER = $(CXX)
$(B)/bin/duet-detector: EXTRA_LDLIBS += $(VISION_LDLIBS)

# ---------------------------------------------------------------------------
# Tests. test_vision_* link the detector (C++, OpenCV) and the renderer.
VISION_TESTS := $(patsubst test/unit/%.c,$(B)/test/%,$(wildcard test/unit/test_vision_*.c)) \
                $(patsubst test/integration/%.c,$(B)/test/%,$(wildcard test/integration/test_vision_*.c))
$(VISION_TESTS): $(LIB_VISION) $(LIB_RENDER)
$(VISION_TESTS): LINKER = $(CXX)
$(VISION_TESTS): EXTRA_LDLIBS += $(VISION_LDLIBS) $(RENDER_LDLIBS)

# ---------------------------------------------------------------------------
# Accuracy on a held-out rendered set (seed 900000: training uses seeds from 1).
BINS += $(B)/bin/duet-eval-vision
$(B)/bin/duet-eval-vision: $(call objs_of,vision/tools/eval_vision.cpp) $(LIB_VISION) $(LIB_RENDER) $(C_LIBS)
	$(link)
$(B)/bin/duet-eval-vision: LINKER = $(CXX)
$(B)/bin/duet-eval-vision: EXTRA_LDLIBS += $(VISION_LDLIBS) $(RENDER_LDLIBS)
$(call objs_of,vision/tools/eval_vision.cpp): EXTRA_CXXFLAGS += $(OPENCV_CFLAGS)

VISION_EVAL_DIR  ?= $(B)/vision/ds_eval_$(VISION_EVAL_SEED)_$(VISION_EVAL_N)
VISION_EVAL_N    ?= 200
VISION_EVAL_SEED ?= 900000
$(VISION_EVAL_DIR)/.stamp: $(B)/bin/duet-export-dataset
	$(B)/bin/duet-export-dataset --seed $(VISION_EVAL_SEED) $(VISION_EVAL_N) $(VISION_EVAL_DIR)
	@touch $@
.PHONY: eval-vision eval-photos
# Realistic renders held out (duet-export-dataset --realistic, seeds 960000+; training
# uses 100000+): random camera heights, zooms, lights, tables; evaluated as photos.
VISION_REAL_DIR  ?= $(B)/vision/ds_real_960000_$(VISION_EVAL_N)
$(VISION_REAL_DIR)/.stamp: $(B)/bin/duet-export-dataset
	$(B)/bin/duet-export-dataset --realistic --seed 960000 $(VISION_EVAL_N) $(VISION_REAL_DIR)
	@touch $@
# Four lines: the lossless frames; as duet-detector sees them from duet-sim (CAMERA's
# JPEG at the quality of config/sim.conf); the same with the D415 depth error model
# (sim.depth_*); the realistic held-out renders without depth (--yolo).
VISION_EVAL_JPEG ?= $(shell sed -n 's/^ *jpeg_quality *= *\([0-9]*\);.*/\1/p' config/sim.conf)
eval-vision: $(B)/bin/duet-eval-vision $(VISION_EVAL_DIR)/.stamp $(VISION_REAL_DIR)/.stamp
	$(B)/bin/duet-eval-vision $(VISION_EVAL_DIR)
	$(B)/bin/duet-eval-vision --config config/sim.conf --jpeg $(VISION_EVAL_JPEG) $(VISION_EVAL_DIR)
	$(B)/bin/duet-eval-vision --config config/sim.conf --jpeg $(VISION_EVAL_JPEG) --depth-noise $(VISION_EVAL_DIR)
	$(B)/bin/duet-eval-vision --yolo $(VISION_REAL_DIR)
# Real photographs in ultralytics' layout (models/README.md): make eval-photos PHOTOS_EVAL=DIR
PHOTOS_EVAL ?=
eval-photos: $(B)/bin/duet-eval-vision
	@test -n "$(PHOTOS_EVAL)" || { echo "eval-photos: set PHOTOS_EVAL=DIR (images/, labels/, data.yaml)"; exit 2; }
	$(B)/bin/duet-eval-vision --yolo $(PHOTOS_EVAL)
# The public real photos of models/photos-manifest.tsv (CC BY 4.0) into
# $(B)/photos/kletech-nutsandbolts/{heldout,train}: clones the source (network, ~60 MB)
# and checks every file's sha256 (tools/fetch_photos.sh). Never part of make test.
.PHONY: photos
photos:
	tools/fetch_photos.sh $(B)/photos/kletech-nutsandbolts

# ---------------------------------------------------------------------------
# Benchmark: end-to-end FPS, ultralytics and onnxruntime baselines in the same run.
BENCHES += $(B)/bench/bench_vision
$(B)/bench/bench_vision: $(call objs_of,tools/bench/bench_vision.cpp) $(LIB_VISION) $(LIB_RENDER) $(C_LIBS)
	$(link)
$(B)/bench/bench_vision: LINKER = $(CXX)
$(B)/bench/bench_vision: EXTRA_LDLIBS += $(VISION_LDLIBS) $(RENDER_LDLIBS)
$(call objs_of,tools/bench/bench_vision.cpp): EXTRA_CXXFLAGS += $(OPENCV_CFLAGS)

# ---------------------------------------------------------------------------
# Training (never part of CI): its own venv with ultralytics from PyPI (~6 GB).
VENV_TRAIN := $(B)/venv-train
.PHONY: train-venv train
train-venv: $(VENV_TRAIN)/.stamp
$(VENV_TRAIN)/.stamp: vision/requirements-train.txt
	python3 -m venv $(VENV_TRAIN)
	$(VENV_TRAIN)/bin/pip install -q --disable-pip-version-check -r vision/requirements-train.txt
	@touch $@
TRAIN_N        ?= 1500
TRAIN_MINUTES  ?= 40
TRAIN_DIR      ?= $(B)/vision/ds_train
# Realistic renders (duet-export-dataset --realistic, seeds 100000+) for real cameras.
TRAIN_REAL_N   ?= 1500
TRAIN_REAL_DIR ?= $(B)/vision/ds_train_real
# PHOTOS=DIR: labelled real photographs (ultralytics layout; models/README.md), each
# written at the PHOTO_SCALES multiples of its fitted size (tools/train_detector.py).
PHOTOS         ?=
PHOTO_SCALES   ?= 1
TRAIN_OUT      ?= models/duet-obb
TRAIN_ARGS     ?=
$(TRAIN_DIR)/.stamp: $(B)/bin/duet-export-dataset
	$(B)/bin/duet-export-dataset --seed 1 $(TRAIN_N) $(TRAIN_DIR)
	@touch $@
$(TRAIN_REAL_DIR)/.stamp: $(B)/bin/duet-export-dataset
	$(B)/bin/duet-export-dataset --realistic --seed 100000 $(TRAIN_REAL_N) $(TRAIN_REAL_DIR)
	@touch $@
# Writes models/duet-obb.pt, models/duet-obb-640x480.onnx, -512x384.onnx, -384x288.onnx
# (detector.model2), -256x192.onnx (detector.model3), .json.
train: train-venv $(TRAIN_DIR)/.stamp $(TRAIN_REAL_DIR)/.stamp
	$(VENV_TRAIN)/bin/python tools/train_detector.py --data $(TRAIN_DIR) --data $(TRAIN_REAL_DIR) \
	  $(foreach p,$(PHOTOS),--photos $(p)) --photo-scales $(PHOTO_SCALES) --time-limit-min $(TRAIN_MINUTES) \
	  --out $(TRAIN_OUT) --export-sizes 480x640,384x512,288x384,192x256 $(TRAIN_ARGS)

# bench_vision times the held-out frames (its default DIR is this set).
bench-run: $(VISION_EVAL_DIR)/.stamp

# ---------------------------------------------------------------------------
# duet-calibrate (docs/calibration.md): camera/arm calibration with ChArUco boards.
BINS += $(B)/bin/duet-calibrate
CALIB_MAIN_SRCS := vision/calib_main.cpp vision/calib_cell.cpp vision/calib_check.cpp
$(B)/bin/duet-calibrate: $(call objs_of,$(CALIB_MAIN_SRCS)) $(LIB_VISION) $(C_LIBS)
	$(link)
$(B)/bin/duet-calibrate: LINKER = $(CXX)
$(B)/bin/duet-calibrate: EXTRA_LDLIBS += $(VISION_LDLIBS)
$(call objs_of,$(CALIB_MAIN_SRCS)): EXTRA_CXXFLAGS += $(OPENCV_CFLAGS)
# make eval-calibrate: calibration in simulation from a perturbed start, 10 views per arm,
# --check, then the cell sorts with the calibrated file (tools/calib_sim.sh, a few
# minutes); ends with `EVAL calibrate pos_err_mm=... rot_err_deg=... residual_px=...`.
.PHONY: eval-calibrate eval-calibrate-run
eval-calibrate: deps
	@$(MAKE) --no-print-directory eval-calibrate-run
eval-calibrate-run: all
	@test/netns tools/calib_sim.sh
