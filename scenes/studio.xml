<?xml version="1.0" encoding="utf-8"?>
<!--
  foldgen look-dev scene "studio": key, fill and rim area lights, a soft constant environment
  and a large ground square that catches the asset's shadows.

  Units and frame (see docs/lookdev.md): foldgen moves the asset so that its bounding box is
  centred on the origin and its bounding sphere has radius 1; z is up. The light rig is written
  for a camera on the -y axis looking towards +y (azimuth -90 degrees); foldgen rotates every
  shape and light of this file about the z axis with the camera, so each frame of a turntable is
  lit the same way (equivalent to the asset turning on a lit turntable). The sensor's pose is set
  by foldgen from the asset's bounds; `fov` here is its field of view along the smaller side.

  $params: every <default> below can be overridden from a recipe ([render] overrides) or from
  the Mitsuba command line (-D name=value). Radiances are linear RGB. `background` is not read by
  Mitsuba: it is the sRGB colour foldgen composites behind the render (emitters are hidden).
-->
<scene version="3.0.0">
    <default name="width" value="512"/>
    <default name="height" value="512"/>
    <default name="spp" value="64"/>
    <default name="sampler" value="independent"/>
    <default name="emitter_samples" value="1"/>
    <default name="bsdf_samples" value="1"/>
    <default name="rfilter" value="box"/>
    <default name="fov" value="35"/>
    <default name="ground_z" value="-1"/>
    <default name="ground_color" value="0.55, 0.55, 0.55"/>
    <default name="ground_radius" value="30"/>
    <default name="environment" value="0.22, 0.23, 0.25"/>
    <default name="key_radiance" value="26, 24.5, 22.5"/>
    <default name="fill_radiance" value="5.85, 6.3, 7.0"/>
    <default name="rim_radiance" value="30, 30, 30"/>
    <default name="background" value="0.93, 0.93, 0.93"/>

    <!-- Direct light only: one light sample and one BSDF sample (combined by multiple importance
         sampling) per camera sample. The constant environment's visibility gives the ambient
         occlusion that darkens fold valleys; the missing interreflection (a path tracer's
         bounce light from the ground and between folds) is made up by a fill 2.25 times as
         strong as it was with the path tracer. bsdf_samples 0 takes 40 % off the render time
         but leaves glossy highlights (the plastic material) speckled at 64 spp. Figures:
         docs/lookdev.md. -->
    <integrator type="direct">
        <integer name="emitter_samples" value="$emitter_samples"/>
        <integer name="bsdf_samples" value="$bsdf_samples"/>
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
            <!-- Box: each pixel keeps its own 64 low-discrepancy samples, which at 512 x 512
                 gives half the Gaussian filter's noise at 64 spp, and splats each sample into
                 one pixel instead of every pixel within 2 pixels (a fifth less render time).
                 On films so small that folds are under a pixel wide, "gaussian" is the less
                 noisy one (docs/lookdev.md). -->
            <rfilter type="$rfilter"/>
        </film>
        <sampler type="$sampler">
            <integer name="sample_count" value="$spp"/>
        </sampler>
    </sensor>

    <!-- Soft fill from every direction, so shadowed fold flanks keep their shape. -->
    <emitter type="constant" id="environment">
        <rgb name="radiance" value="$environment"/>
    </emitter>

    <!-- Key: front left, fairly low (30 degrees) so that each fold is lit on one flank and
         shadowed on the other; 1.5 x 1.5 at distance 4 gives soft-edged shadows. -->
    <shape type="rectangle" id="key">
        <transform name="to_world">
            <scale value="0.75"/>
            <lookat origin="-2.23, -2.66, 2.0" target="0, 0, 0" up="0, 0, 1"/>
        </transform>
        <emitter type="area">
            <rgb name="radiance" value="$key_radiance"/>
        </emitter>
    </shape>

    <!-- Fill: front right, large and dim, opens up the key's shadows (and stands in for the
         bounce light a path tracer would add). -->
    <shape type="rectangle" id="fill">
        <transform name="to_world">
            <scale value="1.25"/>
            <lookat origin="2.77, -3.96, 1.29" target="0, 0, 0" up="0, 0, 1"/>
        </transform>
        <emitter type="area">
            <rgb name="radiance" value="$fill_radiance"/>
        </emitter>
    </shape>

    <!-- Rim: behind and above, draws a bright edge along silhouettes and fold crests. -->
    <shape type="rectangle" id="rim">
        <transform name="to_world">
            <scale value="0.6"/>
            <lookat origin="0.6, 2.8, 2.8" target="0, 0, 0" up="0, 0, 1"/>
        </transform>
        <emitter type="area">
            <rgb name="radiance" value="$rim_radiance"/>
        </emitter>
    </shape>

    <!-- Ground: a square under the asset's lowest point, 2 ground_radius wide; it receives the
         key light's shadow. It turns with the camera (its far edge is straight ahead at
         ground_radius), and the default frame (elevation 25) sees no ground further than 16
         units from the asset, so its edges stay out of view. A rectangle is a two-triangle
         mesh that Embree intersects natively; the disk used before is user geometry,
         intersected through a callback, and cost a quarter more per frame. -->
    <shape type="rectangle" id="ground">
        <transform name="to_world">
            <scale value="$ground_radius"/>
            <translate z="$ground_z"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="$ground_color"/>
        </bsdf>
    </shape>
</scene>
