"""The DepthNoise LeafSystem: the RGB-D camera's depth errors
(:mod:`clue_drake.perception.depth_noise`) between the rendered depth image and every
system that reads depth. It sits on the world side: perception's localisation and the
geometric map see the same noisy image, as they would on a robot."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I

from clue_drake.perception.depth_noise import DepthNoiseParams, add_depth_noise
from clue_drake.util.scratch import Scratch
from clue_drake.util.timing import StageTimer, timed_stage
from clue_drake.world.labels import LabelLookup


class DepthNoise(LeafSystem):
    """Rendered depth (+ label) -> noisy depth.

    .. pydrake_system::

        name: DepthNoise
        input_ports:
        - depth_image
        - label_image
        output_ports:
        - depth_image

    - label_image: optional ImageLabel16I; where connected (and ``lookup`` given), pixels of
      the dark or shiny categories drop out more often. Leave it unconnected when no
      label image is rendered.
    """

    def __init__(self, params: DepthNoiseParams, *, noise_scale: float, seed: int,
                 lookup: LabelLookup | None = None, timer: StageTimer | None = None):
        super().__init__()
        self._timer = timer
        params.validate()
        self._params, self._scale, self._seed = params, float(noise_scale), int(seed)
        shiny = (np.concatenate([lookup.labels_where(kind="object", category=c)
                                 for c in params.shiny_categories])
                 if lookup is not None and params.shiny_categories else None)
        # Label value -> shiny?, over every value a 16-bit label image holds: one lookup
        # per pixel instead of np.isin's sort.
        self._shiny = None
        self._scratch = Scratch()  # the noise's image-size work arrays, kept frame to frame
        if shiny is not None:
            self._shiny = np.zeros(1 << 16, bool)
            self._shiny[shiny.astype(np.uint16)] = True
        self._depth = self.DeclareAbstractInputPort("depth_image", AbstractValue.Make(ImageDepth32F()))
        self._label = self.DeclareAbstractInputPort("label_image", AbstractValue.Make(ImageLabel16I()))
        # Only the images are prerequisites (not time), so the image is computed once per
        # render; the map reads perception's held copy of it, not this port.
        self.DeclareAbstractOutputPort(
            "depth_image", lambda: AbstractValue.Make(ImageDepth32F()), self._calc,
            prerequisites_of_calc={self.input_port_ticket(self._depth.get_index()),
                                   self.input_port_ticket(self._label.get_index())})

    def _calc(self, context, output) -> None:
        # The inputs are evaluated (rendered) outside the timed noise, so that the
        # render counts as the render of the image pull that asked for it.
        image = self._depth.Eval(context)
        label = (self._label.Eval(context) if self._shiny is not None and self._label.HasValue(context)
                 else None)
        output.set_value(self._noisy(image, label))

    @timed_stage("depth_noise")
    def _noisy(self, image: ImageDepth32F, label: ImageLabel16I | None) -> ImageDepth32F:
        if self._scale == 0:  # exactly the rendered image
            return image
        shiny = None if label is None else self._shiny[label.data[:, :, 0].view(np.uint16)]
        out = ImageDepth32F(image.width(), image.height())
        # Straight into the output image's buffer: no copy of the noisy image.
        add_depth_noise(image.data[:, :, 0], self._params, self._scale, self._seed, shiny,
                        out=out.mutable_data[:, :, 0], scratch=self._scratch)
        return out
