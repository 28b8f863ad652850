<scene version="3.0.0">
    <!-- Nalu's blond head lit by a spot light through opacity shadow maps (issue 5).
         hair_shadows=maps: the `osm` emitter's maps shadow the spot (the approximation);
         hair_shadows=rays: the maps are never built and the spot's shadow rays are traced
         against the curves (reference A with max_depth=2, reference B with max_depth=32).
         mi-gems render scenes_xml/nalu_hair_osm.xml -D layout=deep -D slices=4
         Dual scattering (issue 13; the marschner fibre):
         mi-gems render scenes_xml/nalu_hair_osm.xml -D bsdf_type=marschner -D multiple_scattering=dual -D layout=deep -D slices=4
         (-D hair_shadows=rays: the fibres in front counted by shadow rays through the curves;
         its reference: -D bsdf_type=marschner -D hair_shadows=rays -D max_depth=32).
         Strands: scenes_xml/data/nalu_osm_hair.txt, grown by mi_gems.hair.strands
         (BUNDLED["nalu_osm_hair.txt"]; python -m mi_gems.hair.strands regenerates them). -->
    <default name="spp" value="32"/>
    <default name="width" value="96"/>
    <default name="height" value="96"/>
    <default name="max_depth" value="2"/>
    <default name="hair_shadows" value="maps"/>
    <default name="slices" value="16"/>
    <default name="resolution" value="512"/>
    <default name="layout" value="uniform"/>
    <default name="kappa" value="1"/>
    <default name="lod" value="1"/>
    <default name="hair_file" value="data/nalu_osm_hair.txt"/>
    <default name="bsdf_type" value="hair"/>
    <default name="eumelanin" value="0.2"/>
    <default name="pheomelanin" value="0.25"/>
    <default name="multiple_scattering" value="none"/>
    <default name="d_f" value="0.7"/>
    <default name="d_b" value="0.7"/>
    <default name="fibre_count" value="poisson"/>

    <integrator type="osm_path">
        <integer name="max_depth" value="$max_depth"/>
        <string name="shadows" value="$hair_shadows"/>
        <string name="multiple_scattering" value="$multiple_scattering"/>
        <float name="d_f" value="$d_f"/>
        <float name="d_b" value="$d_b"/>
        <string name="fibre_count" value="$fibre_count"/>
    </integrator>

    <sensor type="perspective" id="camera">
        <float name="fov" value="34"/>
        <transform name="to_world">
            <lookat origin="0.2, 0.03, 0.72" target="0, -0.04, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="box"/>
            <string name="pixel_format" value="rgb"/>
        </film>
    </sensor>

    <shape type="linearcurve" id="hair">
        <string name="filename" value="$hair_file"/>
        <bsdf type="$bsdf_type">
            <float name="eumelanin" value="$eumelanin"/>
            <float name="pheomelanin" value="$pheomelanin"/>
        </bsdf>
    </shape>

    <shape type="sphere" id="head">
        <float name="radius" value="0.1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.62, 0.44, 0.34"/></bsdf>
    </shape>

    <shape type="rectangle" id="backdrop">
        <transform name="to_world">
            <scale value="0.6"/>
            <translate value="0, 0, -0.35"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.35"/></bsdf>
    </shape>

    <emitter type="osm" id="key">
        <integer name="slices" value="$slices"/>
        <integer name="resolution" value="$resolution"/>
        <string name="layout" value="$layout"/>
        <float name="kappa" value="$kappa"/>
        <float name="lod" value="$lod"/>
        <emitter type="spot">
            <transform name="to_world">
                <lookat origin="0.32, 0.42, 0.38" target="0, -0.02, 0" up="0, 1, 0"/>
            </transform>
            <float name="cutoff_angle" value="32"/>
            <float name="beam_width" value="26"/>
            <rgb name="intensity" value="1.2"/>
        </emitter>
    </emitter>
</scene>
