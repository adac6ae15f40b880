<?xml version="1.0" encoding="utf-8"?>
<!--
  foldgen look-dev scene "clay": flat, even light. A bright constant environment does most of
  the work (the path tracer turns it into ambient occlusion, which darkens fold valleys) and one
  broad, soft key near the camera adds gentle modelling. No ground: the asset floats on the
  background colour. Frame, units and the rotating rig: see studio.xml and docs/lookdev.md.
-->
<scene version="3.0.0">
    <default name="width" value="512"/>
    <default name="height" value="512"/>
    <default name="spp" value="64"/>
    <default name="sampler" value="independent"/>
    <default name="max_depth" value="4"/>
    <default name="fov" value="35"/>
    <default name="environment" value="0.6, 0.6, 0.6"/>
    <default name="key_radiance" value="3.4, 3.4, 3.4"/>
    <default name="background" value="1, 1, 1"/>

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

    <!-- Broad key 45 degrees left of the camera and 26 degrees up: 4 x 4 at distance 5. -->
    <shape type="rectangle" id="key">
        <transform name="to_world">
            <scale value="2"/>
            <lookat origin="-3.2, -3.3, 2.2" target="0, 0, 0" up="0, 0, 1"/>
        </transform>
        <emitter type="area">
            <rgb name="radiance" value="$key_radiance"/>
        </emitter>
    </shape>
</scene>
