#include "meso/vtu.h"

#include <fstream>

#include "meso/atomic_file.h"
#include "meso/error.h"

namespace meso {

void write_vtu(const Shell& s, const std::string& path) {
    write_atomically(path, [&](const std::string& tmp) {
        std::ofstream out(tmp);
        if (!out) throw Error(path, "cannot open for writing");
        out.precision(9);
        const size_t T = s.tet_count();
        out << "<?xml version=\"1.0\"?>\n"
               "<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
               "<UnstructuredGrid>\n"
            << "<Piece NumberOfPoints=\"" << 4 * T << "\" NumberOfCells=\"" << T << "\">\n";
        out << "<PointData Vectors=\"uvw\">\n<DataArray type=\"Float32\" Name=\"uvw\" "
               "NumberOfComponents=\"3\" format=\"ascii\">\n";
        for (size_t t = 0; t < T; ++t)
            for (int c = 0; c < 4; ++c)
                out << s.uvw[t][c].x << ' ' << s.uvw[t][c].y << ' ' << s.uvw[t][c].z << '\n';
        out << "</DataArray>\n</PointData>\n";
        out << "<CellData Scalars=\"prism\">\n<DataArray type=\"Int32\" Name=\"prism\" format=\"ascii\">\n";
        for (size_t t = 0; t < T; ++t) out << s.prism[t] << '\n';
        out << "</DataArray>\n</CellData>\n";
        out << "<Points>\n<DataArray type=\"Float32\" NumberOfComponents=\"3\" format=\"ascii\">\n";
        for (size_t t = 0; t < T; ++t)
            for (int c = 0; c < 4; ++c) {
                glm::vec3 p = s.vertex(uint32_t(t), c);
                out << p.x << ' ' << p.y << ' ' << p.z << '\n';
            }
        out << "</DataArray>\n</Points>\n<Cells>\n<DataArray type=\"Int64\" Name=\"connectivity\" "
               "format=\"ascii\">\n";
        for (size_t t = 0; t < T; ++t)
            out << 4 * t << ' ' << 4 * t + 1 << ' ' << 4 * t + 2 << ' ' << 4 * t + 3 << '\n';
        out << "</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n";
        for (size_t t = 0; t < T; ++t) out << 4 * (t + 1) << '\n';
        out << "</DataArray>\n<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n";
        for (size_t t = 0; t < T; ++t) out << "10\n";  // VTK_TETRA
        out << "</DataArray>\n</Cells>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n";
        out.flush();
        if (!out) throw Error(path, "write failed");
    });
}

}  // namespace meso
