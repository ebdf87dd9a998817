"""Raster input and output, one module per job: :mod:`~obscurance.io.reading` (the only
module that opens inputs), :mod:`~obscurance.io.mosaic` (a batch's tiles as one raster),
:mod:`~obscurance.io.blockcache` (decoded input blocks shared by the workers),
:mod:`~obscurance.io.geotiff` (the atomic writer), :mod:`~obscurance.io.outputpaths`,
:mod:`~obscurance.io.sideoutputs` (overviews, COG, QGIS style, preview), :mod:`~obscurance.io.vrt`,
:mod:`~obscurance.io.batch_inputs` (a batch's input discovery and output names).
"""
