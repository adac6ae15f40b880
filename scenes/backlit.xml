<?xml version="1.0" encoding="utf-8"?>
<!--
  foldgen look-dev scene "backlit": two strong lights behind the asset, low, facing the camera,
  and a very dim environment on a dark background. Surfaces facing away from the lights stay
  dark; fold crests and the asset's outline catch a bright rim, so the folds read as
  silhouettes. Frame, units and the rotating rig: see studio.xml and docs/lookdev.md.
-->
<scene version="3.0.0">
    <default name="width" value="512"/>
    <default name="height" value="512"/>
    <default name="spp" value="64"/>
    <default name="sampler" value="independent"/>
    <default name="max_depth" value="4"/>
    <default name="fov" value="35"/>
    <default name="environment" value="0.03, 0.035, 0.045"/>
    <default name="back_radiance" value="40, 38, 35"/>
    <default name="side_radiance" value="14, 15, 18"/>
    <default name="background" value="0.06, 0.06, 0.07"/>

    <default name="rfilter" value="box"/>

    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
        <boolean name="hide_emitters" value="true"/>
    </integrator>

    <sensor type="perspective" id="sensor">
        <float name="fov" value="$fov"/>
        <string name="fov_axis" value="smaller"/>
        <transform name="to_world">
            <lookat origin="0, -3.3, 1.4" target="0, 0, 0" up="0, 0, 1"/>
        </transform>
        <film type="hdrfilm" id="film">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <string name="pixel_format" value="rgba"/>
            <!-- Box, as in studio.xml: the Gaussian's atomic splats made two renders of the same
                 seed differ (about 6 % of float pixels, measured on the previews) and its
                 grain survived denoising (docs/lookdev.md). -->
            <rfilter type="$rfilter"/>
        </film>
        <sampler type="$sampler">
            <integer name="sample_count" value="$spp"/>
        </sampler>
    </sensor>

    <emitter type="constant" id="environment">
        <rgb name="radiance" value="$environment"/>
    </emitter>

    <!-- Main back light: behind the asset, 15 degrees up, 1.6 x 1.6 at distance 4. -->
    <shape type="rectangle" id="back">
        <transform name="to_world">
            <scale value="0.8"/>
            <lookat origin="0.5, 3.83, 1.04" target="0, 0, 0" up="0, 0, 1"/>
        </transform>
        <emitter type="area">
            <rgb name="radiance" value="$back_radiance"/>
        </emitter>
    </shape>

    <!-- Cooler kicker from behind-left, grazing, so crests on the other side light up too. -->
    <shape type="rectangle" id="side">
        <transform name="to_world">
            <scale value="0.8"/>
            <lookat origin="-3.5, 2.0, 0.7" target="0, 0, 0" up="0, 0, 1"/>
        </transform>
        <emitter type="area">
            <rgb name="radiance" value="$side_radiance"/>
        </emitter>
    </shape>
</scene>
