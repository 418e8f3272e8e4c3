# Vision: the camera renderer and dataset export (sim/render.c, sim/dataset.c, kept
# here as $(LIB_RENDER) for duet-sim to link), the detector (C++17 OpenCV DNN behind
# vision/detector.h), duet-detector, training/eval/bench targets.

LIB_RENDER := $(B)/lib/libduet_render.a
$(LIB_RENDER): $(call objs_of,sim/render.c sim/dataset.c)
# dataset.c writes PNGs.
RENDER_LDLIBS := -lpng -lz

BINS += $(B)/bin/duet-export-dataset
$(B)/bin/duet-export-dataset: $(call objs_of,vision/tools/export_dataset_main.c) $(LIB_RENDER) $(C_LIBS)
	$(link)
$(B)/bin/duet-export-dataset: EXTRA_LDLIBS += $(RENDER_LDLIBS)

# ---------------------------------------------------------------------------
# Detector library (C++17 + OpenCV 4.6) and duet-detector.
OPENCV_CFLAGS = $(shell pkg-config --cflags opencv4 2>/dev/null)
VISION_LDLIBS := -lopencv_dnn -lopencv_imgcodecs -lopencv_videoio -lopencv_imgproc -lopencv_core
VISION_SRCS   := vision/detector.cpp vision/vgeom.c vision/imgcodec.cpp
LIB_VISION    := $(B)/lib/libduet_vision.a
$(LIB_VISION): $(call objs_of,$(VISION_SRCS))
$(call objs_of,$(filter %.cpp,$(VISION_SRCS)) vision/detector_main.cpp): EXTRA_CXXFLAGS += $(OPENCV_CFLAGS)

BINS += $(B)/bin/duet-detector
$(B)/bin/duet-detector: $(call objs_of,vision/detector_main.cpp) $(LIB_VISION) $(C_LIBS)
	$(link)
$(B)/bin/duet-detector: LINKER = $(CXX)
$(B)/bin/duet-detector: EXTRA_LDLIBS += $(VISION_LDLIBS)

# ---------------------------------------------------------------------------
# Tests. test_render_* link the renderer; test_vision_* the detector (C++, OpenCV).
RENDER_TESTS := $(patsubst test/unit/%.c,$(B)/test/%,$(wildcard test/unit/test_render_*.c))
$(RENDER_TESTS): $(LIB_RENDER)
$(RENDER_TESTS): EXTRA_LDLIBS += $(RENDER_LDLIBS)
VISION_TESTS := $(patsubst test/unit/%.c,$(B)/test/%,$(wildcard test/unit/test_vision_*.c)) \
                $(patsubst test/integration/%.c,$(B)/test/%,$(wildcard test/integration/test_vision_*.c))
$(VISION_TESTS): $(LIB_VISION) $(LIB_RENDER)
$(VISION_TESTS): LINKER = $(CXX)
$(VISION_TESTS): EXTRA_LDLIBS += $(VISION_LDLIBS) $(RENDER_LDLIBS)
